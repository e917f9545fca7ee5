"""The benchmark registry (lanebench.benchmarks): every registered benchmark is checked here without new test code,
a toy fourth benchmark goes through convert -> evaluate -> table -> show on the CLI, and the import graph keeps
its layers.

A registered module that is missing, or lacks a hook, fails these tests: nothing here skips.
"""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

from lanebench import benchmarks
from lanebench.benchmarks import BenchmarkSpec, benchmark_names, get_benchmark, module_of, resolve_reference
from lanebench.cli import main
from lanebench.evaluation import PER_FRAME_KEYS, REQUIRED_HOOKS, per_frame_frame

REPO = Path(__file__).resolve().parents[1]
CONVERTER_HOOKS = ("DATASET", "VERSION", "SPLITS", "read_dataset")
#: Converters of benchmarks with an evaluator also write predictions in the layout the evaluator reads.
PREDICTION_HOOKS = ("write_dataset", "write_prediction_files")
SYNTH_HOOKS = ("DATASET", "PROFILE", "SPLIT_WEIGHTS", "SPLIT_ALIASES", "CONVERT_SPLITS", "plan", "label", "Writer")


def _missing(module: object, names: tuple[str, ...]) -> list[str]:
    return [n for n in names if not hasattr(module, n)]


def check_spec(spec: BenchmarkSpec) -> None:
    """Every module a spec names imports and has its hooks (the errors of a broken spec, not a skip)."""
    conv = module_of(spec.name, "converter")
    assert not _missing(conv, CONVERTER_HOOKS), f"{conv.__name__} lacks {_missing(conv, CONVERTER_HOOKS)}"
    assert set(spec.splits) <= set(conv.SPLITS), f"{spec.name}: splits {spec.splits} not all in {conv.SPLITS}"
    if spec.evaluator is not None:
        ev = module_of(spec.name, "evaluator")
        assert not _missing(ev, REQUIRED_HOOKS), f"{ev.__name__} lacks {_missing(ev, REQUIRED_HOOKS)}"
        assert not _missing(conv, PREDICTION_HOOKS), f"{conv.__name__} lacks {_missing(conv, PREDICTION_HOOKS)}"
    if spec.synth is not None:
        syn = module_of(spec.name, "synth")
        assert not _missing(syn, SYNTH_HOOKS), f"{syn.__name__} lacks {_missing(syn, SYNTH_HOOKS)}"
        assert set(syn.CONVERT_SPLITS.values()) <= set(conv.SPLITS)
    if spec.geometry is not None:
        from lanebench.geometry import get_geometry

        assert get_geometry(spec.geometry).name == spec.geometry
    if spec.lane_writer is not None:
        assert callable(resolve_reference(spec.lane_writer))
    for col in spec.table_columns:
        assert col.key and col.header and col.decimals >= 0


@pytest.mark.parametrize("name", benchmark_names())
def test_registered_modules_import_and_have_their_hooks(name):
    check_spec(get_benchmark(name))


def test_a_spec_whose_module_is_missing_fails():
    spec = BenchmarkSpec("nosuchbench", "No such bench", converter="lanebench.converters.nosuchbench")
    benchmarks.register(spec)
    try:
        with pytest.raises(ModuleNotFoundError, match="nosuchbench"):
            check_spec(spec)
        with pytest.raises(AttributeError, match="has no hook 'read_dataset'"):
            benchmarks.register(BenchmarkSpec("nosuchbench", "x", converter="lanebench.frame"), replace=True)
            benchmarks.hook("nosuchbench", "converter", "read_dataset")
    finally:
        benchmarks.unregister("nosuchbench")
    assert "nosuchbench" not in benchmark_names()


def test_registry_refuses_bad_specs_and_names_the_choices():
    with pytest.raises(ValueError, match="already registered"):
        benchmarks.register(get_benchmark(benchmark_names()[0]))
    with pytest.raises(ValueError, match="lower case"):
        BenchmarkSpec("Bad Name", "x", converter="m")
    with pytest.raises(ValueError, match=r"unknown benchmark 'kitti'; choose one of: " + ", ".join(benchmark_names())):
        get_benchmark("kitti")
    no_evaluator = [n for n in benchmark_names() if not get_benchmark(n).has("evaluator")]
    for name in no_evaluator:
        with pytest.raises(ValueError, match=f"{name!r} \\(it has no evaluator\\)"):
            get_benchmark(name, "evaluator")


def test_registry_is_cheap_to_import():
    import subprocess
    import sys

    code = ("import sys, lanebench.benchmarks as b; b.benchmark_names(); "
            "heavy = [m for m in ('torch', 'cv2', 'scipy', 'pandas') if m in sys.modules]; "
            "local = [m for m in sys.modules if m.startswith(('lanebench.converters.', 'lanebench.evaluators.'))]; "
            "print(heavy, local); sys.exit(1 if heavy or local else 0)")
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    tree = ast.parse((REPO / "lanebench" / "benchmarks.py").read_text(encoding="utf-8"))
    imported = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert imported <= {"__future__", "importlib", "collections", "dataclasses", "types", "typing"}, imported


@pytest.mark.parametrize("name", benchmark_names("evaluator"))
def test_every_evaluator_is_a_cli_choice_with_its_title(name, capsys):
    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    listing = capsys.readouterr().out
    assert name in listing and f"score {get_benchmark(name).title} predictions" in " ".join(listing.split())
    with pytest.raises(SystemExit):
        main(["evaluate", name, "--help"])
    text = capsys.readouterr().out
    assert "--gt" in text and "--pred" in text and "--json" in text


@pytest.mark.parametrize("name", benchmark_names("table"))
def test_every_table_layout_tabulates_and_refuses_other_shapes(name, tmp_path, capsys):
    """A simple-schema results file of every registered table layout makes its table through the CLI; the
    evaluator's table_metrics hook says a foreign metrics mapping is not its shape."""
    spec = get_benchmark(name)
    runs = [{"method": m, "metrics": {c.key: v for c in spec.table_columns}} for m, v in (("A", 10.0), ("B", 20.0))]
    (tmp_path / "r.json").write_text(json.dumps({"benchmark": name, "runs": runs}))
    assert main(["table", str(tmp_path / "r.json"), "--format", "csv"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "method,runs," + ",".join(c.key for c in spec.table_columns) + ",best"
    lower = {c.key for c in spec.table_columns if c.better == "lower"}
    assert out[2].endswith(";".join(c.key for c in spec.table_columns if c.key not in lower))  # B is best
    assert module_of(name, "evaluator").table_metrics({"unrelated": 1}) is None


@pytest.mark.parametrize("name", benchmark_names("synth"))
def test_synth_then_convert_on_the_cli(name, tmp_path, capsys):
    """``lanebench synth NAME`` then ``lanebench convert NAME`` of each synthetic split gives back every frame."""
    from lanebench.synth import plan_frames

    syn = module_of(name, "synth")
    root = tmp_path / "data"
    assert main(["synth", name, str(root), "--frames", "4", "--seed", "1", "--no-progress"]) == 0
    capsys.readouterr()
    written = {s.split for s in plan_frames(name, frames=4, seed=1)}
    total = 0
    for split in sorted(written):
        out = tmp_path / f"{split}.jsonl"
        assert main(["convert", name, "--root", str(root), "--split", syn.CONVERT_SPLITS[split], "--out", str(out),
                     "--no-progress"]) == 0
        header = json.loads(out.read_text().splitlines()[0])
        assert header["dataset"] == name
        total += len(out.read_text().splitlines()) - 1
    assert total == 4
    capsys.readouterr()


# ------------------------------------------------------------------------------------------------ a toy benchmark
@pytest.fixture
def toy():
    """A fourth benchmark registered for one test: CULane's modules under another name."""
    base = get_benchmark("culane")
    spec = BenchmarkSpec(name="toylane", title="ToyLane", converter=base.converter, evaluator=base.evaluator,
                         synth=base.synth, geometry=base.geometry, lane_writer=base.lane_writer,
                         splits=base.splits, image_sizes=base.image_sizes, table_columns=base.table_columns,
                         source_help="CULane's layout under another name")
    benchmarks.register(spec)
    try:
        yield spec
    finally:
        benchmarks.unregister("toylane")


def test_a_toy_fourth_benchmark_goes_through_convert_evaluate_table_show(toy, tmp_path, capsys):
    from lanebench.synth import generate

    check_spec(toy)
    data = tmp_path / "data"
    generate("toylane", data, frames=None, seed=2, splits={"test": 9})
    index = tmp_path / "test.jsonl"
    assert main(["convert", "toylane", "--root", str(data), "--split", "test", "--out", str(index),
                 "--no-progress"]) == 0
    assert json.loads(index.read_text().splitlines()[0])["dataset"] == "toylane"

    # predictions: the ground truth with the last lane of every other frame dropped (so some lanes are missed)
    from lanebench.frame import Frame
    from lanebench.index import iter_index

    frames = list(iter_index(index))
    preds = [Frame(f.image_path, f.image_size, f.lanes[:-1] if k % 2 and f.num_lanes else f.lanes)
             for k, f in enumerate(frames)]
    pred_dir = module_of("toylane", "converter").write_prediction_files(preds, tmp_path / "pred")
    missed = sum(f.num_lanes - p.num_lanes for f, p in zip(frames, preds, strict=True))
    gt_lanes = sum(f.num_lanes for f in frames)

    res = tmp_path / "toylane.json"
    assert main(["evaluate", "toylane", "--gt", f"{data}/", "--pred", f"{pred_dir}/", "--json", str(res)]) == 0
    printed = capsys.readouterr().out
    doc = json.loads(res.read_text())
    assert doc["benchmark"] == "toylane" and doc["evaluator"] == "lanebench.evaluators.culane"
    total = doc["metrics"]["groups"]["total"]["0.5"]
    assert (total["tp"], total["fp"], total["fn"]) == (gt_lanes - missed, 0, missed)
    assert "total" in printed

    assert main(["table", str(res), "--format", "csv"]) == 0
    csv_lines = capsys.readouterr().out.splitlines()
    assert csv_lines[0].startswith("method,runs,total_f1,")
    f1 = 2 * (gt_lanes - missed) / (2 * gt_lanes - missed)
    assert float(csv_lines[1].split(",")[2]) == pytest.approx(100 * f1)

    pics = tmp_path / "pics"
    assert main(["show", "lanes", "--dataset", "toylane", "--gt", str(data), "--pred", str(pred_dir), "--list",
                 str(data / "list" / "test.txt"), "--out", str(pics), "--worst", "2"]) == 0
    text = capsys.readouterr().out
    assert f"scored {len(frames)} images" in text and f"FN {missed}" in text
    assert sorted(p.suffix for p in pics.iterdir()) == [".png"] * 3  # two frames and their grid


# ------------------------------------------------------------------------------------------------ the import graph
_PACKAGES = {"lanebench.converters": "converters", "lanebench.evaluators": "evaluators",
             "lanebench.baselines": "baselines", "lanebench": "lanebench"}
#: The layers, lowest first: a module imports only from its own layer and the layers below it, lazily or not.
LAYERS = (
    ("core", ("lanebench",)),  # frame, errors, registry, evaluation contract, geometry, targets, ...
    ("converters", ("lanebench.converters",)),
    ("evaluators", ("lanebench.evaluators",)),
    ("data", ("lanebench.synth", "lanebench.cache")),
    ("baselines", ("lanebench.baselines",)),
    ("app", ("lanebench.app",)),
    ("cli", ("lanebench.commands", "lanebench.cli", "lanebench.__main__")),
)


def _modules() -> dict[str, Path]:
    out = {}
    for pkg, folder in _PACKAGES.items():
        for path in sorted((REPO / folder).rglob("*.py")):
            rel = path.relative_to(REPO / folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            out[".".join([pkg, *parts])] = path
    return out


def _imports(name: str, path: Path, modules: dict[str, Path], *, lazy: bool) -> set[str]:
    """The lanebench modules ``name`` imports (module level only unless ``lazy``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found: set[str] = set()

    def visit(nodes) -> None:
        for n in nodes:
            if isinstance(n, ast.Import):
                found.update(a.name for a in n.names)
            elif isinstance(n, ast.ImportFrom):
                base = n.module or ""
                if n.level:
                    parts = pkg.split(".")
                    base = ".".join(parts[: len(parts) - n.level + 1] + ([n.module] if n.module else []))
                found.add(base)
                found.update(f"{base}.{a.name}" for a in n.names if f"{base}.{a.name}" in modules)
            elif lazy or isinstance(n, (ast.If, ast.Try, ast.With)):
                if not (isinstance(n, ast.If) and "TYPE_CHECKING" in ast.unparse(n.test)):
                    visit(ast.iter_child_nodes(n))

    visit(ast.walk(tree) if lazy else tree.body)
    return {m for m in found if m in modules}


def _layer(module: str) -> int:
    best = (-1, 0)
    for k, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best[0]:
                best = (len(p), k)
    return best[1]


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            strong(v)
    return out


def _own_benchmark(module: str) -> str | None:
    """The benchmark a converter / evaluator module belongs to (``evaluators/<name>*``), else None."""
    leaf = module.rsplit(".", 1)[-1]
    return next((n for n in benchmark_names() if leaf.startswith(n)), None)


def test_imports_keep_the_layers():
    modules = _modules()
    upward = []
    for name, path in modules.items():
        for m in _imports(name, path, modules, lazy=True):
            if _layer(m) > _layer(name):
                upward.append(f"{name} ({LAYERS[_layer(name)][0]}) imports {m} ({LAYERS[_layer(m)][0]})")
    assert not upward, "\n".join(upward)


def test_no_converter_or_evaluator_imports_the_cli_layer():
    modules = _modules()
    lib = [n for n in modules if n.startswith(("lanebench.converters", "lanebench.evaluators"))]
    bad = [(n, m) for n in lib for m in _imports(n, modules[n], modules, lazy=True)
           if m.startswith(("lanebench.commands", "lanebench.cli"))]
    assert not bad


def test_no_import_cycles():
    """None among module-level imports; with the imports inside functions counted too, only among one benchmark's
    own modules (an entry point that hands over to a sibling scorer on demand, e.g. CULane's ``impl``)."""
    modules = _modules()
    eager = {n: _imports(n, p, modules, lazy=False) for n, p in modules.items()}
    assert _cycles(eager) == []
    lazy = {n: _imports(n, p, modules, lazy=True) for n, p in modules.items()}
    foreign = [c for c in _cycles(lazy) if len({_own_benchmark(m) for m in c}) != 1 or None in map(_own_benchmark, c)]
    assert foreign == [], foreign
    assert "lanebench.baselines.laneaf.trainer" not in lazy["lanebench.baselines.laneaf.inference"]


def test_no_code_outside_a_benchmarks_own_modules_spells_its_name():
    """What ``../shared/hooks/name_literals.py`` checks, with the registry as the one exception: the names of the
    registered benchmarks (those with an evaluator; annotation formats such as ``masks`` are common words)."""
    names = set(benchmark_names("evaluator"))
    offenders = []
    for name, path in _modules().items():
        own = _own_benchmark(name)
        rel = path.relative_to(REPO).as_posix()
        if rel == "lanebench/benchmarks.py" or own is not None or any(f"/{n}/" in rel for n in names):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        docs = {id(n.body[0].value) for n in ast.walk(tree)
                if isinstance(n, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))
                and n.body and isinstance(n.body[0], ast.Expr) and isinstance(n.body[0].value, ast.Constant)}
        spelled = {n.value.strip().lower() for n in ast.walk(tree)
                   if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docs}
        if spelled & names:
            offenders.append(f"{rel}: {', '.join(sorted(spelled & names))}")
    assert not offenders, "\n".join(offenders)


def test_name_literals_hook_agrees():
    """The shared checker (when present) lists only the registry."""
    import subprocess
    import sys

    hook = REPO.parent / "shared" / "hooks" / "name_literals.py"
    if not hook.is_file():
        pytest.skip(f"no {hook}")
    done = subprocess.run([sys.executable, str(hook), str(REPO)], capture_output=True, text=True, timeout=120)
    files = [line.split(":")[0] for line in done.stdout.splitlines()[:-1]]
    assert files in ([], ["lanebench/benchmarks.py"]), done.stdout


# ------------------------------------------------------------------------------------------------ the Result contract
@pytest.mark.parametrize("name", [n for n in benchmark_names("evaluator") if get_benchmark(n).has("synth")])
def test_every_result_keeps_the_contract(name):
    """Each registered evaluator's result, on synthetic frames scored against themselves, has the methods of
    lanebench.evaluation.Result with the meanings the contract gives them."""
    from lanebench.evaluation import Result
    from lanebench.frame import Frame
    from lanebench.synth import iter_samples

    gt = [s.frame for s in iter_samples(name, frames=6, seed=3)]
    pred = [Frame(f.image_path, f.image_size, f.lanes, f.lane_attrs, {**f.attrs, "run_time": 1.0}) for f in gt]
    ev = module_of(name, "evaluator")
    r = ev.evaluate(gt, pred)
    assert isinstance(r, Result)
    rows = list(r.per_frame_rows())
    assert len(rows) == len(gt) and all(isinstance(row["image_path"], str) for row in rows)
    # one per-frame schema: every benchmark's rows start with the same keys, and count the lanes scored
    assert all(tuple(row)[:len(PER_FRAME_KEYS)] == PER_FRAME_KEYS for row in rows), list(rows[0])
    assert [row["gt_lanes"] for row in rows] == [row["pred_lanes"] for row in rows]  # pred = gt here
    assert sum(row["gt_lanes"] for row in rows) > 0
    table = per_frame_frame(r)
    assert list(table.columns[:len(PER_FRAME_KEYS)]) == list(PER_FRAME_KEYS) and len(table) == len(gt)
    assert sorted(row["image_path"] for row in rows) == sorted(f.image_path for f in gt)
    assert _same_numbers(r.to_frame().to_dict("records"), pd_records(r.summary_rows()))  # summary rows, always
    json.dumps(r.metrics(), allow_nan=True)
    assert isinstance(r.format(), str) and isinstance(r.official_text(), str)
    half = ev.evaluate(gt[:3], pred[:3]).merge(ev.evaluate(gt[3:], pred[3:]))
    assert _same_numbers(half.summary_rows(), r.summary_rows())


def pd_records(rows: list[dict]) -> list[dict]:
    import pandas as pd

    return pd.DataFrame(rows).to_dict("records")


def _same_numbers(a: list[dict], b: list[dict]) -> bool:
    return json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True, default=str)


# ------------------------------------------------------------------------------------------------ evaluate and show
@pytest.mark.parametrize("name", [n for n in benchmark_names("evaluator") if get_benchmark(n).has("synth")])
def test_evaluate_and_show_on_the_cli_for_every_benchmark(name, tmp_path, capsys):
    """For every benchmark with an evaluator and a synthetic writer (which must say where its evaluation inputs
    are: ``EVAL_SPLIT``, ``evaluation_inputs``): synthetic data, predictions written by the converter's
    ``write_prediction_files`` (the ground truth, one lane dropped in every other frame), then ``lanebench
    evaluate`` and ``lanebench show lanes`` on the CLI."""
    from lanebench.frame import Frame
    from lanebench.synth import generate

    syn, conv = module_of(name, "synth"), module_of(name, "converter")
    missing = [h for h in ("EVAL_SPLIT", "CONVERT_SPLITS", "evaluation_inputs") if not hasattr(syn, h)]
    assert not missing, f"{syn.__name__} lacks {missing}: a benchmark with an evaluator and a synth writer must say " \
                        "what to evaluate (fails rather than skips, so no registered benchmark goes untested)"
    root = tmp_path / "data"
    generate(name, root, frames=None, seed=4, splits={syn.EVAL_SPLIT: 6})
    gt = list(conv.read_dataset(root, split=syn.CONVERT_SPLITS[syn.EVAL_SPLIT]))
    preds = [Frame(f.image_path, f.image_size, f.lanes[:-1] if k % 2 and f.num_lanes else f.lanes, None,
                   {**f.attrs, "run_time": 1.0}) for k, f in enumerate(gt)]
    pred = conv.write_prediction_files(preds, tmp_path / "pred", gt_frames=gt)
    inputs = syn.evaluation_inputs(root, pred)
    out, rows = tmp_path / "r.json", tmp_path / "rows.jsonl"
    assert main(["evaluate", name, *inputs, "--json", str(out), "--per-frame", str(rows)]) == 0
    doc = json.loads(out.read_text())
    assert doc["benchmark"] == name and doc["evaluator"] == get_benchmark(name).evaluator
    per_frame = [json.loads(line) for line in rows.read_text().splitlines()]
    assert len(per_frame) == len(gt) and all(isinstance(r["image_path"], str) for r in per_frame)
    capsys.readouterr()
    pics = tmp_path / "pics"
    assert main(["show", "lanes", "--dataset", name, *inputs, "--out", str(pics), "--worst", "2"]) == 0
    assert f"scored {len(gt)} images" in capsys.readouterr().out
    assert sorted(p.suffix for p in pics.iterdir()) == [".png"] * 3
