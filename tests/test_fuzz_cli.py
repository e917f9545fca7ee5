"""CLI-level fuzzing: hostile inputs to every convert / evaluate / cache entry point, run in-process.

Seeds are real benchmark files (``../shared/fixtures``: the official cases and the real samples, when present) and
small synthetic datasets made here.  Each example copies one scenario's seed folder, mutates one of its files
(truncation, byte flips, non-finite and huge numbers, deep nesting, other encodings, path components, duplicated or
deleted lines, an empty file) and runs ``lanebench.cli.main`` on it.  Every run must end in a result (exit 0) or in
one error line that names a file (exit 1) or the option (exit 2): no traceback (any exception other than those the
CLI reports escapes ``main`` and fails the test), no signal (a segfault would take pytest down), memory bounded
(the address space is capped while the test runs: a runaway allocation becomes "out of memory", which fails), no
temporary file left behind, nothing written outside the example's folder.

Besides the hand-made scenarios of TuSimple, CULane, LLAMAS and the cache, every registered benchmark is fuzzed
from the registry (:func:`_registry_scenarios`): its convert entry point and, with an evaluator, its evaluate one,
on the benchmark's synthetic writer (``lanebench synth NAME``) or its converter's ``write_dataset``, plus the
CurveLanes and OpenLane 2D fixture cases when present; a new benchmark with a synthetic writer needs no test code.

CI runs 500 examples (about 45 s on 2 busy cores); ``LANEBENCH_FUZZ_EXAMPLES=N`` runs more and
``LANEBENCH_FUZZ_REPORT=FILE`` writes what was tried (``benchmarks/bench_fuzz_cli.py`` does both).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import posixpath
import re
import resource
import shutil
import tempfile
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lanebench.cli import main

EXAMPLES = int(os.environ.get("LANEBENCH_FUZZ_EXAMPLES", "500"))
REPORT = os.environ.get("LANEBENCH_FUZZ_REPORT")
FIXTURES = Path(__file__).resolve().parents[1].parent / "shared" / "fixtures"
OFFICIAL = FIXTURES / "official" / "cases"
REAL = FIXTURES / "real"
#: Address space allowed on top of what the process already maps while the fuzz test runs.
MEMORY_HEADROOM = 3 << 30

TOKENS = ["nan", "NaN", "inf", "-inf", "Infinity", "1e309", "-1e400", "1e308", "9" * 400, "-0", "true", "false",
          "null", '"x"', "[]", "{}", "[" * 200_000, "\x00", "\r", "\t", "\u202e", "\ufeff", "..", "/", "../../evil",
          "/etc/passwd", "C:\\x", "1" * 30, "0x10", "1_0", "٣", "\ud800"]
PATH_TOKENS = ["../../evil", "/abs/evil", "a/../../evil", "./", "//", "\\..\\evil", "x\x00y", "", " "]


@dataclass(frozen=True)
class Scenario:
    name: str
    argv: tuple[str, ...]  # {d} is the example's folder
    files: tuple[str, ...]  # the files (relative to {d}) that may be mutated
    lists: tuple[str, ...] = ()  # of these, list files whose entries are paths


# ---------------------------------------------------------------------------------------------------------------
# seeds


def _write(path: Path, data: str | bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, str):
        data = data.encode("utf-8")
    path.write_bytes(data)


def _synthetic_seeds(root: Path) -> list[tuple[str, Path]]:
    """Small hand-made datasets of every benchmark (no fixtures needed)."""
    import cv2

    rng = np.random.default_rng(0)
    out = []
    # TuSimple: 3 frames, GT and predictions
    ts = root / "syn_tusimple"
    h = list(range(160, 720, 10))
    gt_lines, pred_lines = [], []
    for i in range(3):
        lanes = [[int(x) if 200 <= y else -2 for x, y in zip(np.linspace(300 + 200 * k, 500 + 150 * k, len(h)), h,
                                                             strict=True)] for k in range(3)]
        raw = f"clips/0/{i}/20.jpg"
        gt_lines.append(json.dumps({"lanes": lanes, "h_samples": h, "raw_file": raw}))
        pred_lines.append(json.dumps({"lanes": [[x + 3 if x > 0 else x for x in lane] for lane in lanes],
                                      "raw_file": raw, "run_time": 10}))
    _write(ts / "gt.json", "\n".join(gt_lines) + "\n")
    _write(ts / "pred.json", "\n".join(pred_lines) + "\n")
    out.append(("syn_tusimple", ts))
    # CULane: 3 frames, list + labels + predictions
    cu = root / "syn_culane"
    names = [f"driver_1/a.MP4/{i:05d}" for i in range(3)]
    _write(cu / "data/list/test.txt", "".join(f"/{n}.jpg\n" for n in names))
    for n in names:
        lanes = [" ".join(f"{x:.3f} {y}" for x, y in zip(np.linspace(500 + 300 * k, 700 + 200 * k, 10),
                                                        range(590, 290, -30), strict=True)) for k in range(2)]
        _write(cu / f"data/{n}.lines.txt", "\n".join(lanes) + "\n")
        _write(cu / f"pred/{n}.lines.txt", "\n".join(lanes[:1]) + "\n")
    out.append(("syn_culane", cu))
    # cache: an index of 3 tiny frames and a tiny geometry
    ca = root / "syn_cache"
    frames = []
    for i in range(3):
        rel = f"imgs/{i}.png"
        (ca / "imgs").mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(ca / rel), rng.integers(0, 256, (32, 64, 3), dtype=np.uint8))
        frames.append({"image": rel, "size": [32, 64],
                       "lanes": [{"points": [[10.0 + 5 * i, 31.0], [20.0, 16.0], [30.0, 2.0]]}], "attrs": {}})
    header = {"lanebench_index": 1, "dataset": "culane", "split": "test", "converter_version": "1",
              "source_root": str(ca)}
    _write(ca / "index.jsonl", "".join(json.dumps(r) + "\n" for r in [header, *frames]))
    _write(ca / "geometry.json", json.dumps({"name": "tiny", "image_size": [32, 64], "crop_top": 0,
                                             "resize_to": None, "output_stride": 4, "line_width": 1}))
    out.append(("syn_cache", ca))
    return out


# Hand-made seeds of the annotation formats that have neither a synthetic writer nor a ``write_dataset`` (a new
# benchmark with either needs no entry here; test_every_registered_benchmark_is_fuzzed fails for one with neither).
_CVAT_SEED = """<?xml version="1.0" encoding="utf-8"?>
<annotations>
  <version>1.1</version>
  <image id="0" name="seq/0001.jpg" subset="test" width="64" height="32">
    <polyline label="lane" occluded="0" points="10.0,31.0;20.5,16.0;30.0,2.0" z_order="0">
      <attribute name="type">solid</attribute>
    </polyline>
    <polyline label="lane" occluded="1" points="40,31;44,16;50,2"/>
  </image>
  <image id="1" name="seq/0002.jpg" subset="test" width="64" height="32">
  </image>
</annotations>
"""


def _masks_seed(d: Path) -> None:
    import cv2

    for i in range(2):
        m = np.zeros((32, 64), np.uint8)
        cv2.polylines(m, [np.array([[8 + 4 * i, 31], [24, 2]], np.int32)], False, 1, 3)
        cv2.polylines(m, [np.array([[50, 31], [40 - 2 * i, 2]], np.int32)], False, 2, 3)
        (d / "cam").mkdir(parents=True, exist_ok=True)
        assert cv2.imwrite(str(d / "cam" / f"{i}.png"), m)


HAND_SEEDS = {"cvat": lambda d: _write(d / "annotations.xml", _CVAT_SEED), "masks": _masks_seed}


def _files_of(d: Path) -> tuple[str, ...]:
    return tuple(sorted(p.relative_to(d).as_posix() for p in d.rglob("*") if p.is_file()))


def _registry_scenarios(root: Path) -> list[tuple[Scenario, Path]]:
    """One convert scenario per registered benchmark and one evaluate scenario per evaluator, from the registry:
    the benchmark's synthetic writer (``lanebench synth NAME``: ``EVAL_SPLIT``, ``CONVERT_SPLITS``,
    ``evaluation_inputs``) with predictions from its converter's ``write_prediction_files``; a format without a
    writer gets synthetic frames through its converter's ``write_dataset``, or a :data:`HAND_SEEDS` folder."""
    from lanebench.benchmarks import benchmark_names, get_benchmark, module_of
    from lanebench.frame import Frame
    from lanebench.synth import generate

    sc: list[tuple[Scenario, Path]] = []
    donor: list[Frame] = []
    for name in benchmark_names():
        spec, conv = get_benchmark(name), module_of(name, "converter")
        d = root / f"reg_{name}"
        d.mkdir(parents=True)
        convert = ("convert", name, "--root", "{d}", "--out", "{d}/out/i.jsonl", "--no-progress")
        if spec.has("synth"):
            syn = module_of(name, "synth")
            data = d / "data"
            generate(name, data, frames=None, seed=0, splits={syn.EVAL_SPLIT: 2})
            gt = list(conv.read_dataset(data, split=syn.CONVERT_SPLITS[syn.EVAL_SPLIT]))
            donor = donor or gt
            convert = ("convert", name, "--root", "{d}/data", "--split", syn.CONVERT_SPLITS[syn.EVAL_SPLIT],
                       "--out", "{d}/out/i.jsonl", "--no-progress")
            if spec.has("evaluator"):
                preds = [Frame(f.image_path, f.image_size, f.lanes[:-1] if k % 2 and f.num_lanes else f.lanes, None,
                               {**f.attrs, "run_time": 1.0}) for k, f in enumerate(gt)]
                pred = conv.write_prediction_files(preds, d / "pred", gt_frames=gt)
                inputs = [a.replace(str(d), "{d}") for a in syn.evaluation_inputs(data, pred)]
                files = _files_of(d)
                sc.append((Scenario(f"reg_{name}/evaluate", ("evaluate", name, *inputs, "--json", "{d}/out/r.json",
                                                             "--per-frame", "{d}/out/f.jsonl"), files), d))
        elif hasattr(conv, "write_dataset") and donor:
            conv.write_dataset(donor, d)
        elif name in HAND_SEEDS:
            HAND_SEEDS[name](d)
        else:
            continue
        files = tuple(f for f in _files_of(d) if not f.startswith("pred/"))
        sc.append((Scenario(f"reg_{name}/convert", convert, files), d))
        (d / "out").mkdir(exist_ok=True)
    return sc


def _new_fixture_seeds(root: Path) -> list[tuple[Scenario, Path]]:
    """Scenarios on the CurveLanes and OpenLane 2D fixture cases (first few frames, ``mixed`` predictions), when
    ``../shared/fixtures`` has them."""
    sc: list[tuple[Scenario, Path]] = []
    cl_cases = FIXTURES / "curvelanes" / "cases"
    if cl_cases.is_dir():
        d = root / "fx_curvelanes"
        entries = (cl_cases / "gt/valid/valid.txt").read_text(encoding="utf-8").splitlines(keepends=True)[:3]
        _write(d / "gt/valid/valid.txt", "".join(entries))
        stems = [posixpath.splitext(posixpath.basename(e.strip()))[0] for e in entries]
        sizes = json.loads((cl_cases / "gt/image_sizes.json").read_text(encoding="utf-8"))
        _write(d / "gt/image_sizes.json", json.dumps({s: sizes[s] for s in stems if s in sizes}))
        for s in stems:
            for src, dst in ((cl_cases / "gt/valid/labels", d / "gt/valid/labels"),
                             (cl_cases / "pred/mixed", d / "pred")):
                if (src / f"{s}.lines.json").is_file():
                    _write(dst / f"{s}.lines.json", (src / f"{s}.lines.json").read_bytes())
        files = _files_of(d)
        for impl in ("condlanenet", "ufldv2"):
            sc.append((Scenario(f"fx_curvelanes/evaluate-{impl}", (
                "evaluate", "curvelanes", "--gt", "{d}/gt", "--pred", "{d}/pred", "--impl", impl, "--image-sizes",
                "{d}/gt/image_sizes.json", "--json", "{d}/out/r.json"), files, ("gt/valid/valid.txt",)), d))
        sc.append((Scenario("fx_curvelanes/convert", (
            "convert", "curvelanes", "--root", "{d}/gt", "--split", "valid", "--image-sizes", "{d}/gt/image_sizes.json",
            "--out", "{d}/out/i.jsonl", "--no-progress"), tuple(f for f in files if f.startswith("gt/")),
            ("gt/valid/valid.txt",)), d))
    ol_cases = FIXTURES / "openlane2d" / "cases"
    if ol_cases.is_dir():
        d = root / "fx_openlane2d"
        entries = (ol_cases / "test_list.txt").read_text(encoding="utf-8").splitlines(keepends=True)[:2]
        _write(d / "test_list.txt", "".join(entries))
        for e in entries:
            rel = posixpath.splitext(e.strip())[0] + ".json"
            for src, dst in ((ol_cases / "annotations", d / "annotations"),
                             (ol_cases / "results/mixed", d / "results")):
                if (src / rel).is_file():
                    _write(dst / rel, (src / rel).read_bytes())
        files = _files_of(d)
        sc.append((Scenario("fx_openlane2d/evaluate", (
            "evaluate", "openlane2d", "--gt", "{d}/annotations/", "--pred", "{d}/results/", "--list",
            "{d}/test_list.txt", "--json", "{d}/out/r.json"), files, ("test_list.txt",)), d))
        sc.append((Scenario("fx_openlane2d/convert", (
            "convert", "openlane2d", "--root", "{d}/annotations", "--list", "{d}/test_list.txt", "--out",
            "{d}/out/i.jsonl", "--no-progress"), tuple(f for f in files if not f.startswith("results/")),
            ("test_list.txt",)), d))
    for _, d in sc:
        (d / "out").mkdir(exist_ok=True)
    return sc


def _fixture_seeds(root: Path) -> list[tuple[str, Path]]:
    """Seeds copied from the official cases and the real samples (first few frames only: examples stay fast)."""
    out = []
    if not OFFICIAL.is_dir():
        return out
    ts = root / "off_tusimple"
    gt = (OFFICIAL / "tusimple/gt.json").read_text(encoding="utf-8").splitlines(keepends=True)[:4]
    pred = (OFFICIAL / "tusimple/pred/extra_one.json").read_text(encoding="utf-8").splitlines(keepends=True)[:4]
    _write(ts / "gt.json", "".join(gt))
    _write(ts / "pred.json", "".join(pred))
    out.append(("off_tusimple", ts))
    cu = root / "off_culane"
    entries = (OFFICIAL / "culane/data/list/test.txt").read_text(encoding="utf-8").splitlines()[:4]
    _write(cu / "data/list/test.txt", "".join(e + "\n" for e in entries))
    for e in entries:
        rel = e.strip().lstrip("/").rsplit(".", 1)[0] + ".lines.txt"
        for src, dst in ((OFFICIAL / "culane/data" / rel, cu / "data" / rel),
                         (OFFICIAL / "culane/pred/mixed" / rel, cu / "pred" / rel)):
            if src.is_file():
                _write(dst, src.read_bytes())
    out.append(("off_culane", cu))
    ll = root / "off_llamas"
    labels = sorted((OFFICIAL / "llamas/labels/valid").rglob("*.json"))[:2]
    for lab in labels:
        rel = lab.relative_to(OFFICIAL / "llamas/labels/valid")
        _write(ll / "labels/valid" / rel, lab.read_bytes())
        pred_file = OFFICIAL / "llamas/pred/mixed" / rel.with_suffix(".lines.txt")
        if pred_file.is_file():
            _write(ll / "pred" / rel.with_suffix(".lines.txt"), pred_file.read_bytes())
    out.append(("off_llamas", ll))
    if REAL.is_dir():
        rt = root / "real_tusimple"
        lines = (REAL / "tusimple/train_set/label_data_0313.json").read_text(encoding="utf-8").splitlines(True)[:3]
        _write(rt / "train_set/label_data_0313.json", "".join(lines))
        out.append(("real_tusimple", rt))
        rc = root / "real_culane"
        files = sorted((REAL / "culane/driver_23_30frame").rglob("*.lines.txt"))[:3]
        for f in files:
            _write(rc / f.relative_to(REAL / "culane"), f.read_bytes())
        _write(rc / "list/test.txt", "".join("/" + f.relative_to(REAL / "culane").as_posix()
                                             .replace(".lines.txt", ".jpg") + "\n" for f in files))
        out.append(("real_culane", rc))
    return out


def _scenarios(seeds: dict[str, Path]) -> list[tuple[Scenario, Path]]:
    sc: list[tuple[Scenario, Path]] = []
    for name in ("syn_tusimple", "off_tusimple"):
        if name in seeds:
            sc.append((Scenario(f"{name}/evaluate", ("evaluate", "tusimple", "--gt", "{d}/gt.json", "--pred",
                                                     "{d}/pred.json", "--json", "{d}/out/r.json", "--per-frame",
                                                     "{d}/out/f.jsonl"), ("gt.json", "pred.json")), seeds[name]))
            sc.append((Scenario(f"{name}/convert", ("convert", "tusimple", "--root", "{d}", "--list", "gt.json",
                                                    "--out", "{d}/out/i.jsonl", "--no-progress", "--on-error",
                                                    "skip"), ("gt.json",)), seeds[name]))
    if "real_tusimple" in seeds:
        sc.append((Scenario("real_tusimple/convert", ("convert", "tusimple", "--root", "{d}", "--list",
                                                      "train_set/label_data_0313.json", "--out", "{d}/out/i.jsonl",
                                                      "--no-progress"), ("train_set/label_data_0313.json",)),
                   seeds["real_tusimple"]))
    for name in ("syn_culane", "off_culane"):
        if name not in seeds:
            continue
        d = seeds[name]
        files = tuple(sorted(p.relative_to(d).as_posix() for p in d.rglob("*") if p.is_file()))
        for impl in ("official", "laneatt", "continuous"):
            sc.append((Scenario(f"{name}/evaluate-{impl}", ("evaluate", "culane", "--gt", "{d}/data", "--pred",
                                                            "{d}/pred", "--list", "{d}/data/list/test.txt",
                                                            "--impl", impl, "--csv", "{d}/out/r.csv"),
                                files, ("data/list/test.txt",)), d))
        sc.append((Scenario(f"{name}/convert", ("convert", "culane", "--root", "{d}/data", "--list",
                                                "list/test.txt", "--out", "{d}/out/i.jsonl", "--no-progress"),
                            tuple(f for f in files if f.startswith("data/")), ("data/list/test.txt",)), d))
    if "real_culane" in seeds:
        d = seeds["real_culane"]
        files = tuple(sorted(p.relative_to(d).as_posix() for p in d.rglob("*") if p.is_file()))
        sc.append((Scenario("real_culane/convert", ("convert", "culane", "--root", "{d}", "--list", "list/test.txt",
                                                    "--out", "{d}/out/i.jsonl", "--no-progress", "--on-error",
                                                    "skip"), files, ("list/test.txt",)), d))
    if "off_llamas" in seeds:
        d = seeds["off_llamas"]
        files = tuple(sorted(p.relative_to(d).as_posix() for p in d.rglob("*") if p.is_file()))
        for impl in ("official", "continuous"):
            sc.append((Scenario(f"off_llamas/evaluate-{impl}", ("evaluate", "llamas", "--gt", "{d}/labels/valid",
                                                                "--pred", "{d}/pred", "--impl", impl, "--json",
                                                                "{d}/out/r.json"), files), d))
        sc.append((Scenario("off_llamas/convert", ("convert", "llamas", "--root", "{d}", "--split", "valid",
                                                   "--out", "{d}/out/i.jsonl", "--no-progress"),
                            tuple(f for f in files if f.startswith("labels/"))), d))
    if "syn_cache" in seeds:
        d = seeds["syn_cache"]
        sc.append((Scenario("syn_cache/build", ("cache", "build", "{d}/index.jsonl", "--geometry",
                                                "{d}/geometry.json", "--out", "{d}/out/cache", "--no-progress",
                                                "--shard-size", "2"), ("index.jsonl", "geometry.json")), d))
        built = d.parent / "syn_cache_built"
        shutil.copytree(d, built)
        rc = _run([a.replace("{d}", str(built)) for a in ("cache", "build", "{d}/index.jsonl", "--geometry",
                                                          "{d}/geometry.json", "--out", "{d}/cache",
                                                          "--no-progress", "--shard-size", "2")])[0]
        assert rc == 0, "the cache seed must build"
        files = tuple(sorted(p.relative_to(built).as_posix() for p in (built / "cache").rglob("*") if p.is_file()
                             and not p.name.startswith(".")))
        for action in (("cache", "verify", "{d}/cache"), ("cache", "info", "{d}/cache"),
                       ("cache", "build", "{d}/index.jsonl", "--geometry", "{d}/geometry.json", "--out", "{d}/cache",
                        "--no-progress", "--shard-size", "2")):
            sc.append((Scenario(f"syn_cache_built/{action[1]}", action, files), built))
    return sc


# ---------------------------------------------------------------------------------------------------------------
# mutations


def _mutate(data: bytes, op: str, a: int, b: int, token: str, is_list: bool) -> bytes:
    n = len(data)
    pos = a % (n + 1)
    if op == "truncate":
        return data[:pos]
    if op == "flip" and n:
        i = a % n
        return data[:i] + bytes([data[i] ^ (1 << (b % 8))]) + data[i + 1:]
    if op == "insert":
        return data[:pos] + token.encode("utf-8", "surrogatepass") + data[pos:]
    if op == "number":
        spans = [m.span() for m in re.finditer(rb"-?\d+(\.\d+)?", data)]
        if spans:
            s, e = spans[a % len(spans)]
            return data[:s] + token.encode("utf-8", "surrogatepass") + data[e:]
        return data + token.encode("utf-8", "surrogatepass")
    lines = data.splitlines(keepends=True)
    if op == "dup_line" and lines:
        i = a % len(lines)
        return b"".join(lines[: i + 1] + [lines[i]] + lines[i + 1:])
    if op == "del_line" and lines:
        i = a % len(lines)
        return b"".join(lines[:i] + lines[i + 1:])
    if op == "path" and is_list and lines:
        i = a % len(lines)
        bad = PATH_TOKENS[b % len(PATH_TOKENS)]
        line = lines[i].decode("utf-8", "replace")
        head, _, tail = line.rstrip("\n").rpartition("/")
        new = f"{head}/{bad}{tail}\n" if b % 2 else f"{bad}{line.lstrip('/')}"
        return b"".join(lines[:i] + [new.encode("utf-8", "surrogatepass")] + lines[i + 1:])
    if op == "utf16":
        return data.decode("utf-8", "replace").encode("utf-16")
    if op == "latin1":
        return data[:pos] + "é".encode("latin-1") + data[pos:]
    if op == "bytes":
        return data[:pos] + bytes([0xFF, 0xFE, 0x80 + b % 64]) + data[pos:]
    if op == "empty":
        return b""
    return data


OPS = ("truncate", "flip", "insert", "number", "dup_line", "del_line", "path", "utf16", "latin1", "bytes", "empty")


# ---------------------------------------------------------------------------------------------------------------
# running


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse usage errors (2) and --help (0)
            rc = exc.code if isinstance(exc.code, int) else 1
    return rc, out.getvalue(), err.getvalue()


def _check(rc: int, stdout: str, stderr: str, box: Path, work: Path, argv: list[str]) -> str:
    """The outcome's kind; fails the test when the run broke a rule."""
    where = f"{' '.join(argv)}\nrc={rc}\nstderr: {stderr[-2000:]}"
    assert rc in (0, 1, 2), where
    assert "Traceback" not in stderr, where
    assert "out of memory" not in stderr, "memory bound exceeded: " + where
    assert sorted(p.name for p in box.iterdir()) == [work.name], "wrote outside the example folder: " + where
    left = [p for p in work.rglob("*.tmp")]
    assert not left, f"temporary files left: {left}\n" + where
    if rc == 0:
        return "ok"
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    if rc == 1 and not lines and argv[:2] == ["cache", "verify"]:
        assert str(work) in stdout, where  # verify's report of a damaged cache (on stdout, exit 1)
        return "damaged"
    assert lines, "an error exit without a message: " + where
    last = lines[-1]
    assert last.startswith(("lanebench", "usage:")) or "error" in last, where
    if rc == 1:
        # the file is named: one under the example's folder, or the path the original tool itself would open
        # (LaneATT's os.path.join(DIR, '/abs/entry') is '/abs/entry')
        named = str(work) in last or re.search(r"error: /[^:]*[^/:]\.\w+(:\d+)?: ", last) is not None
        assert named, "the error line names no input file: " + where
        return "error"
    return "usage"


@contextlib.contextmanager
def _memory_cap(headroom: int):
    """Cap the address space at what is mapped now plus ``headroom`` (restored afterwards)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    try:
        with open("/proc/self/statm") as fh:
            mapped = int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        yield
        return
    cap = mapped + headroom
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz_seeds")
    seeds = dict(_synthetic_seeds(root))
    seeds.update(_fixture_seeds(root))
    for seed in seeds.values():
        (seed / "out").mkdir(exist_ok=True)
    found = _scenarios(seeds) + _registry_scenarios(root / "registry") + _new_fixture_seeds(root / "fixtures")
    if not OFFICIAL.is_dir():
        print(f"fuzz: {FIXTURES} absent, synthetic seeds only")
    return found


def test_every_registered_benchmark_is_fuzzed(scenarios):
    """Each registry entry has a convert scenario, and each evaluator an evaluate one (a new benchmark with a
    synthetic writer or a ``write_dataset`` is fuzzed with no new test code; one with neither fails here)."""
    from lanebench.benchmarks import benchmark_names

    names = {sc.name for sc, _ in scenarios}
    missing = [f"reg_{n}/convert" for n in benchmark_names() if f"reg_{n}/convert" not in names]
    missing += [f"reg_{n}/evaluate" for n in benchmark_names("evaluator") if f"reg_{n}/evaluate" not in names]
    assert not missing, f"not fuzzed: {missing}"


def test_every_seed_runs_clean(scenarios, tmp_path):
    """Unmutated, every scenario scores or converts (so a mutation is what makes a run fail)."""
    for sc, seed in scenarios:
        box = tmp_path / sc.name.replace("/", "_")
        box.mkdir()
        work = box / "w"
        shutil.copytree(seed, work)
        argv = [a.replace("{d}", str(work)) for a in sc.argv]
        rc, out, err = _run(argv)
        assert rc == 0, f"{' '.join(argv)}: {err}"


_stats: Counter = Counter()


@settings(max_examples=EXAMPLES, deadline=None, derandomize=not REPORT,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                 HealthCheck.data_too_large])
@given(data=st.data())
def test_mutated_inputs_end_in_a_result_or_one_error_line(scenarios, data):
    sc, seed = data.draw(st.sampled_from(scenarios), label="scenario")
    rel = data.draw(st.sampled_from(sc.files), label="file")
    op = data.draw(st.sampled_from(OPS), label="op")
    a = data.draw(st.integers(0, 1 << 20), label="a")
    b = data.draw(st.integers(0, 255), label="b")
    token = data.draw(st.sampled_from(TOKENS), label="token")
    with tempfile.TemporaryDirectory() as tmp:
        box = Path(tmp)
        work = box / "w"
        shutil.copytree(seed, work, symlinks=True)
        target = work / rel
        target.write_bytes(_mutate(target.read_bytes(), op, a, b, token, rel in sc.lists))
        argv = [x.replace("{d}", str(work)) for x in sc.argv]
        with _memory_cap(MEMORY_HEADROOM):
            rc, out, err = _run(argv)
        kind = _check(rc, out, err, box, work, argv)
    _stats[(sc.name, op, kind)] += 1
    _stats["cases"] += 1
    _stats[kind] += 1
    if REPORT:
        rows = {"cases": _stats["cases"], **{k: _stats[k] for k in ("ok", "error", "usage", "damaged")},
                "by_scenario_op_outcome": {" ".join(k): v for k, v in sorted((k, v) for k, v in _stats.items()
                                                                              if isinstance(k, tuple))}}
        Path(REPORT).write_text(json.dumps(rows, indent=1) + "\n", encoding="utf-8")
