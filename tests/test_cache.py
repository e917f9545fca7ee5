"""Training cache: shards + manifest, atomic writes, resume after SIGKILL, workers, verify, config refusal."""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import cv2
import numpy as np
import pytest

from lanebench.cache import BackendError, CacheError, CacheReader, build_cache, read_manifest, verify_cache
from lanebench.errors import LaneFormatError
from lanebench.frame import Frame
from lanebench.index import IndexHeader, iter_index, write_index

N_FRAMES = 10
SHARD = 3  # -> 4 shards: 3 + 3 + 3 + 1 frames
CONFIG = {"sample": "toy", "geometry": {"name": "toy-8x16", "out": [8, 16]}}


def toy_sample(frame: Frame, image: np.ndarray) -> dict[str, np.ndarray]:
    """Stand-in for the LaneAF sample function: depends on the image and on the lanes."""
    small = cv2.resize(image, (16, 8), interpolation=cv2.INTER_AREA)
    instance = np.zeros((8, 16), np.uint8)
    for i, lane in enumerate(frame.lanes, start=1):
        pts = np.clip((lane / 4).astype(int), 0, [15, 7])
        instance[pts[:, 1], pts[:, 0]] = i
    haf = small[..., 1].astype(np.float32) / 255 - np.float32(0.5) + np.float32(1e-4)
    vaf = np.stack([haf, small[..., 2].astype(np.float32) / 7], axis=-1)
    return {"image": np.ascontiguousarray(small[..., ::-1]), "instance": instance, "haf": haf, "vaf": vaf}


def make_dataset(root: Path, n: int = N_FRAMES, seed: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    frames = []
    for i in range(n):
        rel = f"imgs/{i:03d}.png"
        (root / "imgs").mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(root / rel), rng.integers(0, 256, (32, 64, 3), dtype=np.uint8))
        lanes = [rng.uniform([0, 0], [63, 31], (int(rng.integers(2, 6)), 2)) for _ in range(int(rng.integers(0, 4)))]
        frames.append(Frame(rel, (32, 64), lanes, attrs={"split": "train"}))
    index = root / "index.jsonl"
    write_index(index, IndexHeader("synth", "train", "1", str(root)), frames)
    return index


def tree(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (relative path -> bytes)."""
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def assert_same_tree(a: Path, b: Path) -> None:
    ta, tb = tree(a), tree(b)
    assert sorted(ta) == sorted(tb), f"file sets differ: {sorted(set(ta) ^ set(tb))}"
    differing = [k for k in ta if ta[k] != tb[k]]
    assert not differing, f"files differ: {differing}"


def build(index: Path, out: Path, **kw) -> object:
    kw.setdefault("shard_size", SHARD)
    kw.setdefault("progress", False)
    kw.setdefault("fsync", False)
    return build_cache(index, out, kw.pop("sample_fn", toy_sample), sample_config=kw.pop("sample_config", CONFIG),
                       **kw)


@pytest.fixture(scope="module")
def by_value():
    """Let loky workers unpickle this module's functions (the test module is not importable by name there)."""
    import cloudpickle

    module = sys.modules[__name__]
    cloudpickle.register_pickle_by_value(module)
    yield
    cloudpickle.unregister_pickle_by_value(module)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return make_dataset(tmp_path_factory.mktemp("data"))


@pytest.fixture(scope="module")
def baseline(dataset, tmp_path_factory) -> Path:
    """An uninterrupted one-worker build: what every other build must equal byte for byte."""
    out = tmp_path_factory.mktemp("baseline") / "cache"
    build(dataset, out, workers=1)
    return out


def test_reader_gives_back_each_sample_as_zero_copy_memmap_views(dataset, baseline):
    frames = list(iter_index(dataset))
    reader = CacheReader(baseline)
    assert len(reader) == N_FRAMES and len(reader.manifest.shards) == 4
    assert set(reader.arrays) == {"image", "instance", "haf", "vaf"}
    for i, frame in enumerate(frames):
        want = toy_sample(frame, cv2.imread(str(dataset.parent / frame.image_path), cv2.IMREAD_COLOR))
        got = reader[i]
        assert reader.image_path(i) == frame.image_path
        for name in want:
            assert got[name].dtype == want[name].dtype and np.array_equal(got[name], want[name]), (i, name)
            assert not got[name].flags.writeable and not got[name].flags.owndata
    shard = reader.shard(1)
    assert isinstance(shard["haf"], np.memmap) and shard["haf"].mode == "r"
    assert np.shares_memory(reader[4]["haf"], shard["haf"])  # frame 4 is the 2nd frame of shard 1
    assert np.array_equal(reader[-1]["vaf"], reader[N_FRAMES - 1]["vaf"])
    with pytest.raises(IndexError, match="out of range"):
        reader[N_FRAMES]
    clone = pickle.loads(pickle.dumps(reader))
    assert len(pickle.dumps(reader)) < 10_000  # the maps are not pickled
    assert np.array_equal(clone[7]["image"], reader[7]["image"])


def test_manifest_holds_config_frames_and_sha256_of_every_shard_file(dataset, baseline):
    man = read_manifest(baseline)
    assert man.complete and man.num_frames == N_FRAMES and man.shard_size == SHARD
    assert list(man.frames) == [f.image_path for f in iter_index(dataset)]
    assert man.config["sample"] == CONFIG and man.config["float16"] is False and man.config["shard_size"] == SHARD
    assert man.config["index"]["sha256"] == hashlib.sha256(dataset.read_bytes()).hexdigest()
    assert [(s.start, s.stop) for s in man.shards] == [(0, 3), (3, 6), (6, 9), (9, 10)]
    for shard in man.shards:
        for name, rec in shard.files.items():
            data = (baseline / shard.dirname / rec.file).read_bytes()
            assert rec.file == f"{name}.npy" and rec.nbytes == len(data)
            assert rec.sha256 == hashlib.sha256(data).hexdigest()
        on_disk = json.loads((baseline / shard.dirname / "shard.json").read_text())
        assert on_disk == shard.to_dict()
    assert not list(baseline.rglob(".*")), "no temporary or lock file is left behind"


def strided_sample(frame: Frame, image: np.ndarray) -> dict[str, np.ndarray]:
    """toy_sample with a non-contiguous image view and a big-endian float map."""
    s = toy_sample(frame, image)
    return {"image": image[::4, ::4, ::-1], "haf": s["haf"].astype(">f4"), "instance": s["instance"]}


@pytest.mark.parametrize("sample_fn", [toy_sample, strided_sample])
def test_shard_files_are_np_save_of_the_stacked_samples(dataset, tmp_path, sample_fn):
    """The shard writer writes each frame's data after one header instead of stacking the shard: the files are
    byte for byte what np.save writes for the stack (caches of earlier versions stay valid and resumable)."""
    import io

    from lanebench.cache import load_image

    out = tmp_path / "cache"
    build(dataset, out, workers=1, sample_fn=sample_fn)
    frames = list(iter_index(dataset))
    for shard in read_manifest(out).shards:
        samples = [sample_fn(f, load_image(dataset.parent, f)) for f in frames[shard.start:shard.stop]]
        for name, rec in shard.files.items():
            stack = np.empty((len(samples), *samples[0][name].shape), samples[0][name].dtype)  # np.stack: native
            for j, sample in enumerate(samples):
                stack[j] = sample[name]
            want = io.BytesIO()
            np.save(want, stack, allow_pickle=False)
            assert (out / shard.dirname / rec.file).read_bytes() == want.getvalue(), (shard.dirname, name)


class ReusingSample:
    """A sample function that hands back the same buffer at every call (its values change with the frame)."""

    def __init__(self) -> None:
        self.buf = np.zeros(3, np.int64)

    def __call__(self, frame: Frame, image: np.ndarray) -> dict[str, np.ndarray]:
        self.buf[:] = [int(image[0, 0, 0]), len(frame.lanes), int(image[-1, -1, 2])]
        return {"x": self.buf}


def test_a_sample_function_that_reuses_its_buffer_gives_each_frames_values(dataset, tmp_path):
    """The shard is written when its frames are all made: each frame's arrays are copied when made, so a buffer
    the sample function reuses does not leave the last frame's values in every row."""
    from lanebench.cache import load_image

    out = tmp_path / "cache"
    build(dataset, out, workers=1, sample_fn=ReusingSample())
    want = [ReusingSample()(f, load_image(dataset.parent, f))["x"].copy() for f in iter_index(dataset)]
    reader = CacheReader(out)
    got = [np.asarray(reader[i]["x"]) for i in range(len(reader))]
    assert len({tuple(w) for w in want}) > 1  # the frames do differ
    np.testing.assert_array_equal(np.stack(got), np.stack(want))


@pytest.mark.parametrize("part", [np.float32(3.5) * np.ones((), np.float32), np.zeros((0, 4), np.uint8),
                                  np.arange(6, dtype=">i4").reshape(2, 3), np.arange(12.0).reshape(3, 4)[:, ::2]],
                         ids=["0-d", "empty", "big-endian", "strided"])
def test_shard_arrays_of_any_shape_are_np_save_of_their_stack(part):
    import io

    from lanebench.cache.shards import _write_npy

    parts = [part, (part + 1).astype(part.dtype), part]
    stack = np.empty((3, *part.shape), part.dtype)
    stack[:] = parts
    got, want = io.BytesIO(), io.BytesIO()
    _write_npy(got, parts)
    np.save(want, stack, allow_pickle=False)
    assert got.getvalue() == want.getvalue()


def test_float16_stores_floating_arrays_as_half_and_keeps_integer_arrays(dataset, baseline, tmp_path):
    out = tmp_path / "f16"
    build(dataset, out, float16=True)
    full, half = CacheReader(baseline), CacheReader(out)
    assert half.arrays["haf"].dtype == "<f2" and half.arrays["vaf"].dtype == "<f2"
    assert half.arrays["image"] == full.arrays["image"] and half.arrays["instance"] == full.arrays["instance"]
    for i in (0, 5, 9):
        assert np.array_equal(half[i]["vaf"], full[i]["vaf"].astype(np.float16))
        assert np.array_equal(half[i]["image"], full[i]["image"])
    assert half.config["float16"] is True


@pytest.mark.parametrize("backend", ["loky", "threading"])
def test_two_workers_give_byte_identical_cache(dataset, baseline, tmp_path, backend, by_value):
    out = tmp_path / "cache"
    report = build(dataset, out, workers=2, backend=backend)
    assert report.shards_built == 4 and report.shards_reused == 0
    assert_same_tree(out, baseline)


KILL_SCRIPT = """
import importlib.util, sys
import cloudpickle
spec = importlib.util.spec_from_file_location("lb_test_cache_child", {test_file!r})
mod = importlib.util.module_from_spec(spec)
sys.modules[spec.name] = mod
spec.loader.exec_module(mod)
cloudpickle.register_pickle_by_value(mod)
from pathlib import Path
mod.build(Path({index!r}), Path({out!r}), workers={workers})
print("build finished")
"""


@pytest.mark.parametrize("workers", [1, 2])
def test_build_killed_with_sigkill_resumes_to_byte_identical_cache(dataset, baseline, tmp_path, workers):
    out = tmp_path / "cache"
    script = KILL_SCRIPT.format(test_file=__file__, index=str(dataset), out=str(out), workers=workers)
    env = {**os.environ, "LANEBENCH_CACHE_TEST_KILL_SHARD": "2"}
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], env=env, capture_output=True, text=True,
                          timeout=120)
    assert "build finished" not in proc.stdout
    if workers == 1:  # the build process itself was killed, mid-shard 2
        assert proc.returncode == -signal.SIGKILL, proc.stderr
        assert (out / "shards/00001/shard.json").is_file()
        assert not (out / "shards/00002/shard.json").exists()
        assert list((out / "shards/00002").glob(".*.tmp")), "the killed shard left a partial temporary file"
        assert (out / "shards/00002/haf.npy").is_file()  # one array was renamed into place before the kill
    else:  # a loky worker was killed; the parent fails
        assert proc.returncode != 0 and "Terminated" in proc.stderr, proc.stderr
    man = read_manifest(out)
    assert not man.complete and not man.shards
    with pytest.raises(CacheError, match="unfinished"):
        CacheReader(out)
    assert not verify_cache(out).ok
    report = build(dataset, out, workers=1)
    if workers == 1:
        assert (report.shards_reused, report.shards_built) == (2, 2)
    assert report.shards_reused + report.shards_built == 4
    assert_same_tree(out, baseline)
    assert verify_cache(out).ok


def failing_sample(frame: Frame, image: np.ndarray) -> dict[str, np.ndarray]:
    if frame.image_path == "imgs/004.png":
        raise RuntimeError("simulated crash")
    return toy_sample(frame, image)


@pytest.fixture
def unfinished(dataset, tmp_path) -> Path:
    """A cache whose build stopped in shard 1 (shard 0 finished)."""
    out = tmp_path / "unfinished"
    with pytest.raises(RuntimeError, match="simulated crash") as exc:
        build(dataset, out, sample_fn=failing_sample)
    if sys.version_info >= (3, 11):
        assert "'imgs/004.png' (frame 4 of" in "".join(exc.value.__notes__)
    assert (out / "shards/00000/shard.json").is_file() and not read_manifest(out).complete
    return out


@pytest.mark.parametrize("change, key", [
    ({"float16": True}, "float16"),
    ({"sample_config": {**CONFIG, "geometry": {"name": "toy-4x8", "out": [4, 8]}}}, "sample.geometry"),
    ({"shard_size": 4}, "shard_size"),
    ({"index": "other"}, "index.sha256"),
])
def test_resuming_into_a_cache_of_another_config_is_refused(dataset, unfinished, baseline, tmp_path, change, key):
    change = dict(change)
    index = dataset
    if change.pop("index", None):
        index = make_dataset(tmp_path / "other", n=N_FRAMES, seed=1)
    for target in (unfinished, baseline):
        before = tree(target)
        with pytest.raises(CacheError, match=f"another config.*{key.replace('.', '[.]')}"):
            build(index, target, **change)
        assert tree(target) == before, "a refused build must not touch the cache"


def test_same_config_resumes_an_exception_interrupted_build(dataset, unfinished, baseline):
    report = build(dataset, unfinished)
    assert (report.shards_reused, report.shards_built) == (1, 3)
    assert_same_tree(unfinished, baseline)


def test_rebuilding_a_complete_cache_does_nothing(dataset, baseline):
    before = tree(baseline)
    report = build(dataset, baseline)
    assert (report.shards_built, report.shards_reused, report.frames_built) == (0, 4, 0)
    assert tree(baseline) == before


def test_rebuilding_a_complete_cache_repairs_shards_whose_files_are_missing_resized_or_flipped(dataset, baseline,
                                                                                                tmp_path):
    import shutil

    out = tmp_path / "cache"
    shutil.copytree(baseline, out)
    (out / "shards/00000/instance.npy").unlink()
    vaf = out / "shards/00002/vaf.npy"
    vaf.write_bytes(vaf.read_bytes()[:-8])
    (out / "shards/00003/shard.json").unlink()
    haf = out / "shards/00001/haf.npy"  # same size, one byte flipped: the manifest's sha256 catches it (issue 11.10)
    flipped = bytearray(haf.read_bytes())
    flipped[-3] ^= 0x01
    haf.write_bytes(bytes(flipped))
    assert verify_cache(out).bad_shards == (0, 1, 2, 3)
    report = build(dataset, out)
    assert (report.shards_built, report.shards_reused, report.frames_built) == (4, 0, 10)
    assert report.repaired[0] == "shard 00000 (frames 0-2): instance.npy: missing"
    assert report.repaired[1].startswith("shard 00001 (frames 3-5): haf.npy: sha256 mismatch")
    assert report.repaired[2:] == (f"shard 00002 (frames 6-8): vaf.npy: {vaf.stat().st_size - 8} bytes, the record "
                                   f"says {vaf.stat().st_size}",
                                   "shard 00003 (frames 9-9): shard.json: missing or unreadable")
    text = report.format()  # what 'lanebench cache build' prints
    assert "rebuilt 4 finished shard(s)" in text and "nothing to do" not in text
    assert "  shard 00000 (frames 0-2): instance.npy: missing" in text.splitlines()
    assert verify_cache(out).bad_shards == ()
    assert_same_tree(out, baseline)  # the manifest is rewritten byte for byte
    again = build(dataset, out)
    assert (again.shards_built, again.repaired) == (0, ()) and "nothing to do" in again.format()


def test_a_planted_shard_link_is_replaced_never_written_through(dataset, baseline, unfinished, tmp_path):
    """Issue 11.9: shards/NNNNN as a symbolic link (a valid copy of the shard elsewhere, or an empty folder)."""
    import shutil

    out = tmp_path / "cache"
    shutil.copytree(baseline, out)
    elsewhere = tmp_path / "elsewhere"
    shutil.move(out / "shards/00003", elsewhere)
    (out / "shards/00003").symlink_to(elsewhere, target_is_directory=True)
    before = tree(elsewhere)
    report = build(dataset, out)
    assert report.shards_built == 1 and report.repaired == ("shard 00003 (frames 9-9): shards/00003: a symbolic link",)
    assert not (out / "shards/00003").is_symlink() and tree(elsewhere) == before
    assert_same_tree(out, baseline)

    empty = tmp_path / "empty"
    empty.mkdir()
    (unfinished / "shards/00003").symlink_to(empty, target_is_directory=True)
    build(dataset, unfinished)
    assert list(empty.iterdir()) == [] and not (unfinished / "shards/00003").is_symlink()
    assert_same_tree(unfinished, baseline)


def test_resume_of_an_unfinished_build_names_the_finished_shard_it_rebuilds(dataset, unfinished, baseline):
    path = unfinished / "shards/00000/haf.npy"
    data = bytearray(path.read_bytes())
    data[-1] ^= 0x01
    path.write_bytes(bytes(data))
    report = build(dataset, unfinished)
    assert (report.shards_reused, report.shards_built) == (0, 4)
    assert len(report.repaired) == 1 and report.repaired[0].startswith("shard 00000 (frames 0-2): haf.npy: sha256")
    assert_same_tree(unfinished, baseline)


def test_verify_names_the_shard_with_a_flipped_byte(baseline, tmp_path):
    import shutil

    out = tmp_path / "cache"
    shutil.copytree(baseline, out)
    path = out / "shards/00002/vaf.npy"
    data = bytearray(path.read_bytes())
    data[-5] ^= 0x01
    path.write_bytes(bytes(data))
    (out / "shards/00000/instance.npy").unlink()
    report = verify_cache(out)
    assert not report.ok and report.bad_shards == (0, 2)
    text = report.format()
    assert "shard 00002 (frames 6-8" in text and "vaf.npy: sha256 mismatch" in text
    assert "shard 00000" in text and "instance.npy: missing" in text
    assert "shard 00001" not in text and "shard 00003" not in text


def test_missing_or_wrong_size_image_names_the_file(dataset, tmp_path, capfd):
    import shutil

    root = tmp_path / "data"
    shutil.copytree(dataset.parent, root)
    (root / "imgs/004.png").unlink()
    capfd.readouterr()
    with pytest.raises(LaneFormatError, match=r"imgs/004\.png: image file not found \(needed by frame 4 of") as exc:
        build(root / "index.jsonl", tmp_path / "c1", root=root)
    assert exc.value.path == str(root / "imgs/004.png")
    assert capfd.readouterr().err == ""  # our error only: cv2.imread is not asked (it prints a WARN line)
    cv2.imwrite(str(root / "imgs/004.png"), np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(LaneFormatError, match=r"004\.png: image is 10x10 \(HxW\) but the index says 32x64"):
        build(root / "index.jsonl", tmp_path / "c2", root=root)


def test_sample_function_must_give_fixed_names_dtypes_and_shapes(dataset, tmp_path):
    def uneven(frame, image):
        out = toy_sample(frame, image)
        if frame.image_path == "imgs/001.png":
            out["haf"] = out["haf"][:4]
        return out

    with pytest.raises(ValueError, match=r"haf: <f4\[4, 16\].*'imgs/001\.png' but .*haf: <f4\[8, 16\].*000\.png"):
        build(dataset, tmp_path / "cache", sample_fn=uneven)
    with pytest.raises(ValueError, match="numeric numpy array"):
        build(dataset, tmp_path / "cache2", sample_fn=lambda f, im: {"image": [1, 2]})


def test_refuses_a_non_empty_directory_that_is_not_a_cache(dataset, tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(CacheError, match="not empty and holds no manifest.json"):
        build(dataset, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


@pytest.mark.parametrize("backend, module", [("dask", "distributed"), ("ray", "ray")])
def test_cluster_backend_without_its_package_is_a_clear_error(dataset, tmp_path, monkeypatch, backend, module):
    monkeypatch.setitem(sys.modules, module, None)  # makes "import <module>" fail
    with pytest.raises(BackendError, match=f"backend '{backend}' needs .*pip install"):
        build(dataset, tmp_path / "cache", backend=backend)


def test_dask_backend_gives_the_same_cache(dataset, baseline, tmp_path, by_value):
    pytest.importorskip("distributed", reason="dask backend needs the optional 'distributed' package")
    out = tmp_path / "cache"
    build(dataset, out, backend="dask", workers=2)
    assert_same_tree(out, baseline)


# ---------------------------------------------------------------------------------------------------------------
# the LaneAF cache through the CLI (lanebench cache build / verify / info)


def run_cli(*argv: str) -> int:
    import argparse

    from lanebench.commands import cache as cache_command

    parser = argparse.ArgumentParser(prog="lanebench")
    cache_command.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["cache", *argv])
    return args.func(args)


@pytest.fixture(scope="module")
def culane_like(tmp_path_factory) -> Path:
    """5 CULane-sized frames (1640 x 590 JPEGs) with slot attributes, and their index."""
    root = tmp_path_factory.mktemp("culane")
    rng = np.random.default_rng(7)
    grad = np.linspace(0, 200, 1640, dtype=np.float32)[None, :, None]
    frames = []
    for i in range(5):
        rel = f"driver_00/{i:05d}.jpg"
        (root / "driver_00").mkdir(exist_ok=True)
        img = np.clip(grad + rng.normal(0, 20, (590, 1640, 3)), 0, 255).astype(np.uint8)
        cv2.imwrite(str(root / rel), img)
        lanes, attrs = [], []
        for slot, x0 in enumerate((300.0, 700.0, 1000.0, 1400.0)):
            if rng.random() < 0.8:
                ys = np.arange(589.0, 260.0, -20.0)
                lanes.append(np.stack([x0 + (820 - x0) * (589 - ys) / 400 + rng.normal(0, 2), ys], axis=1))
                attrs.append({"slot": slot})
        frames.append(Frame(rel, (590, 1640), lanes, lane_attrs=attrs))
    write_index(root / "train.jsonl", IndexHeader("culane", "train", "1", str(root)), frames)
    return root


def test_cli_builds_the_laneaf_cache_and_info_and_verify_describe_it(culane_like, tmp_path, capsys):
    from lanebench.targets import laneaf_sample

    out = tmp_path / "cache"
    index = culane_like / "train.jsonl"
    assert run_cli("build", str(index), "--geometry", "laneaf-culane", "--out", str(out), "--shard-size", "2",
                   "--float16", "--no-progress") == 0  # --root defaults to the header's source_root
    assert "5 frames in 3 shard(s)" in capsys.readouterr().out
    reader = CacheReader(out)
    assert reader.config["sample"]["geometry"]["name"] == "laneaf-culane"
    for i, frame in enumerate(iter_index(index)):
        want = laneaf_sample(frame, cv2.imread(str(culane_like / frame.image_path)), "laneaf-culane")
        got = reader[i]
        assert got["image"].shape == (288, 832, 3) and got["instance"].shape == (72, 208)
        assert np.array_equal(got["image"], want["image"]) and np.array_equal(got["instance"], want["instance"])
        assert got["vaf"].dtype == np.float16 and np.array_equal(got["vaf"], want["vaf"].astype(np.float16))
        assert np.array_equal(got["haf"], want["haf"].astype(np.float16))
    assert run_cli("info", str(out)) == 0
    info = capsys.readouterr().out
    assert "status:     complete" in info and "geometry:   laneaf-culane (crop_top=14," in info
    assert "float16:    yes" in info and "shards:     3, 2 frames each (last one 1)" in info
    assert "image      uint8     288x832x3" in info and "vaf        float16   72x208x2" in info
    assert run_cli("verify", str(out), "--no-progress") == 0
    assert capsys.readouterr().out.rstrip().endswith(": OK")
    path = out / "shards/00001/instance.npy"
    data = bytearray(path.read_bytes())
    data[200] ^= 0xFF
    path.write_bytes(bytes(data))
    assert run_cli("verify", str(out), "--no-progress") == 1
    text = capsys.readouterr().out
    assert "1 bad shard(s)" in text and "shard 00001 (frames 2-3, shards/00001): instance.npy: sha256" in text


def test_cli_laneaf_cache_is_byte_identical_with_one_and_two_workers(culane_like, tmp_path):
    index = str(culane_like / "train.jsonl")
    for workers in ("1", "2"):
        assert run_cli("build", index, "--geometry", "laneaf-culane", "--out", str(tmp_path / workers),
                       "--shard-size", "2", "--workers", workers, "--no-progress") == 0
    assert_same_tree(tmp_path / "1", tmp_path / "2")


def test_cli_refuses_to_resume_with_another_geometry_or_float16(culane_like, tmp_path):
    out = tmp_path / "cache"
    index = str(culane_like / "train.jsonl")
    assert run_cli("build", index, "--geometry", "laneaf-culane", "--out", str(out), "--no-progress") == 0
    with pytest.raises(CacheError, match=r"another config.*sample\.geometry\.crop_top: cache has 14, this build has "
                                         r"16.*sample\.geometry\.name: cache has 'laneaf-culane'"):
        run_cli("build", index, "--geometry", "laneaf-tusimple", "--out", str(out), "--no-progress")
    with pytest.raises(CacheError, match="float16: cache has False, this build has True"):
        run_cli("build", index, "--geometry", "laneaf-culane", "--out", str(out), "--float16", "--no-progress")


def test_cli_missing_image_and_frame_of_another_size_are_named(culane_like, tmp_path, capsys):
    import shutil

    root = tmp_path / "data"
    shutil.copytree(culane_like, root)
    (root / "driver_00/00003.jpg").unlink()
    with pytest.raises(LaneFormatError, match=r"driver_00/00003\.jpg: image file not found \(needed by frame 3"):
        run_cli("build", str(root / "train.jsonl"), "--geometry", "laneaf-culane", "--root", str(root),
                "--out", str(tmp_path / "c1"), "--no-progress")
    with pytest.raises(LaneFormatError, match=r"driver_00/00000\.jpg: frame is 590x1640 \(HxW\) but geometry "
                                              r"'laneaf-tusimple' is for 720x1280 images"):
        run_cli("build", str(culane_like / "train.jsonl"), "--geometry", "laneaf-tusimple", "--out",
                str(tmp_path / "c2"), "--no-progress")
    assert run_cli("build", str(culane_like / "train.jsonl"), "--out", str(tmp_path / "c3"), "--geometry", "nope",
                   "--no-progress") == 1
    err = capsys.readouterr().err
    assert "unknown geometry 'nope'" in err and "or a .json / .toml geometry file" in err


def test_cli_geometry_may_be_a_json_or_toml_file(culane_like, tmp_path):
    from lanebench.geometry import Geometry
    from lanebench.targets import laneaf_sample

    index = culane_like / "train.jsonl"
    custom = Geometry("culane-w32", (590, 1640), 14, (576, 1664), line_width=32, label_style="culane")
    (tmp_path / "w32.json").write_text(json.dumps(custom.to_dict(), indent=1))
    (tmp_path / "quarter.toml").write_text('name = "culane-quarter"\nimage_size = [590, 1640]\ncrop_top = 14\n'
                                           'input_scale = 0.25\nlabel_style = "culane"\n')  # no resize_to: none
    quarter = Geometry("culane-quarter", (590, 1640), 14, None, input_scale=0.25, label_style="culane")
    frame = next(iter(iter_index(index)))
    image = cv2.imread(str(culane_like / frame.image_path))
    for name, geometry, out_size in (("w32.json", custom, (72, 208)), ("quarter.toml", quarter, (36, 102))):
        out = tmp_path / f"cache-{name}"
        assert run_cli("build", str(index), "--geometry", str(tmp_path / name), "--out", str(out), "--shard-size",
                       "3", "--no-progress") == 0
        reader = CacheReader(out)
        assert reader.config["sample"]["geometry"] == geometry.to_dict()
        want = laneaf_sample(frame, image, geometry)
        assert reader[0]["instance"].shape == out_size
        assert all(np.array_equal(reader[0][k], want[k]) for k in want)
    preset = laneaf_sample(frame, image, "laneaf-culane")["instance"]
    assert not np.array_equal(CacheReader(tmp_path / "cache-w32.json")[0]["instance"], preset)  # lines 32 px wide


def test_cli_geometry_file_may_derive_from_a_preset(culane_like, tmp_path):
    """A file with "base" is a preset with fields replaced, made as a training config makes it
    (lanebench.geometry.derive_geometry)."""
    from lanebench.errors import LaneFormatError
    from lanebench.geometry import derive_geometry

    index = culane_like / "train.jsonl"
    (tmp_path / "q.json").write_text(json.dumps({"base": "laneaf-culane", "input_scale": 0.25}))
    out = tmp_path / "cache"
    assert run_cli("build", str(index), "--geometry", str(tmp_path / "q.json"), "--out", str(out), "--shard-size",
                   "3", "--no-progress") == 0
    want = derive_geometry("laneaf-culane", {"input_scale": 0.25})
    assert CacheReader(out).config["sample"]["geometry"] == want.to_dict()
    assert want.name == "laneaf-culane+input_scale=0.25" and want.output_size == (36, 104)
    (tmp_path / "bad.json").write_text(json.dumps({"base": "laneaf-culane", "colour": 1}))
    from lanebench.commands.cache import load_geometry_file

    with pytest.raises(LaneFormatError, match=r"bad.json: unknown geometry field\(s\) 'colour'"):
        load_geometry_file(tmp_path / "bad.json")


@pytest.mark.parametrize("name, text, match", [
    ("bad.json", '{\n "name": "x",\n "crop_top": 14,,\n}', r"bad\.json:3: not valid JSON"),
    ("bad.toml", 'name = "x"\ncrop_top = \n', r"bad\.toml: not valid TOML"),
    ("list.json", "[590, 1640]", "expected one object of geometry fields, got list"),
    ("extra.json", '{"name": "x", "image_size": [590, 1640], "crop_top": 14, "crop": 2}',
     r"unknown geometry field\(s\) 'crop'; known: name, image_size"),
    ("short.json", '{"name": "x", "image_size": [590, 1640]}', r"missing geometry field\(s\) 'crop_top'"),
    ("value.toml", 'name = "x"\nimage_size = [590, 1640]\ncrop_top = 600\n',
     r"value\.toml: Geometry 'x': crop_top must be in \[0, 590\)"),
    ("absent.json", None, r"absent\.json: geometry file not found"),
])
def test_cli_bad_geometry_file_is_named(culane_like, tmp_path, name, text, match):
    if text is not None:
        (tmp_path / name).write_text(text)
    with pytest.raises(LaneFormatError, match=match):
        run_cli("build", str(culane_like / "train.jsonl"), "--geometry", str(tmp_path / name), "--out",
                str(tmp_path / "cache"), "--no-progress")
    assert not (tmp_path / "cache").exists()


def _all_actions(parser):
    import argparse

    for action in parser._actions:
        yield action
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                yield from _all_actions(child)


def test_cli_cache_and_demo_counts_take_the_one_positive_integer_type(capsys):
    import argparse

    from lanebench.commands import _args
    from lanebench.commands import cache as cache_command
    from lanebench.commands import demo as demo_command

    parser = argparse.ArgumentParser(prog="lanebench")
    sub = parser.add_subparsers(dest="command")
    cache_command.add_parser(sub)
    demo_command.add_parser(sub)
    counts = [a for a in _all_actions(parser) if a.dest in ("workers", "shard_size", "frames", "epochs", "threads")]
    assert len(counts) == 6 and all(a.type is _args.positive_int for a in counts)
    build_argv = ["cache", "build", "i.jsonl", "--geometry", "laneaf-culane", "--out", "o"]
    for argv, got in ((build_argv + ["--workers", "0"], "0"), (build_argv + ["--shard-size", "x"], "'x'"),
                      (["demo", "--frames", "0"], "0"), (["demo", "--threads", "-1"], "-1")):
        with pytest.raises(SystemExit) as info:
            parser.parse_args(argv)
        assert info.value.code == 2 and f"expected a positive integer, got {got}" in capsys.readouterr().err


def test_cache_modules_do_not_import_torch():
    code = ("import sys, lanebench.cache, lanebench.cache.laneaf, lanebench.commands.cache; "
            "assert 'torch' not in sys.modules, 'torch imported'")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
