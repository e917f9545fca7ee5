"""``lanebench.torch_metric.LaneMetric``: the in-loop metric equals the offline evaluator, over batches and over DDP.

The DDP test starts 2 gloo processes; each gets a random part of every fixture case's frames, in random batches,
and ``compute()`` on every rank must equal one offline ``lanebench.evaluate`` call on all the frames.
"""

from __future__ import annotations

import json
import math
import os
import random
import socket
from pathlib import Path

import pytest

pytest.importorskip("torchmetrics")

import lanebench  # noqa: E402
from lanebench.errors import LaneFormatError  # noqa: E402
from lanebench.frame import Frame  # noqa: E402
from lanebench.torch_metric import LaneMetric  # noqa: E402


def _culane_cases(fixtures: Path, limit: int) -> list[tuple[str, list[Frame], list[Frame]]]:
    from lanebench.converters.culane import label_path_for, parse_lines_txt

    data = fixtures / "official" / "cases" / "culane" / "data"
    gt = lanebench.read("culane", data, list_path="list/test.txt")
    cases = []
    for variant in sorted(p for p in (fixtures / "official" / "cases" / "culane" / "pred").iterdir() if p.is_dir()):
        preds = []
        try:
            for f in gt:
                path = variant / label_path_for(f.image_path)
                if path.is_file():  # a missing file: no detections (the frame is left out)
                    lanes = [lane for lane in parse_lines_txt(path.read_text(), path=str(path)) if len(lane)]
                    preds.append(Frame(f.image_path, f.image_size, lanes))
        except (LaneFormatError, ValueError):  # a malformed variant is the file-level runner's business
            continue
        cases.append((f"culane/{variant.name}", gt, preds))
    return cases[:limit]


def _llamas_cases(fixtures: Path, limit: int) -> list[tuple[str, list[Frame], list[Frame]]]:
    from lanebench.converters.llamas import read_predictions

    root = fixtures / "official" / "cases" / "llamas"
    gt = lanebench.read("llamas", root, split="valid")
    cases = []
    for variant in sorted(p for p in (root / "pred").iterdir() if p.is_dir()):
        try:
            preds = list(read_predictions(variant, split="valid"))
            lanebench.evaluate("llamas", gt, preds)
        except (LaneFormatError, ValueError):  # missing files: the original fails, so does the offline call
            continue
        cases.append((f"llamas/{variant.name}", gt, preds))
    return cases[:limit]


def _tusimple_cases(fixtures: Path, limit: int) -> list[tuple[str, list[Frame], list[Frame]]]:
    from lanebench.converters.tusimple import read_label_file

    root = fixtures / "official" / "cases" / "tusimple"
    gt = list(read_label_file(root / "gt.json"))
    rows = {f.image_path: f.attrs["h_samples"] for f in gt}
    cases = []
    for path in sorted((root / "pred").glob("*.json")):
        try:
            preds = list(read_label_file(path, h_samples=rows))
            lanebench.evaluate("tusimple", gt, preds)
        except (LaneFormatError, ValueError, KeyError):
            continue
        cases.append((f"tusimple/{path.stem}", gt, preds))
    return cases[:limit]


def _all_cases(fixtures: Path) -> list[tuple[str, list[Frame], list[Frame]]]:
    return _culane_cases(fixtures, 6) + _llamas_cases(fixtures, 4) + _tusimple_cases(fixtures, 6)


def _params(name: str) -> dict:
    bench = name.split("/")[0]
    return {"iou_thresholds": (0.3, 0.5, 0.75)} if bench in ("culane", "llamas") else {}


def _same(a, b) -> bool:
    """Equal metrics mappings, NaN equal to NaN."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def _batched(metric: LaneMetric, gt: list[Frame], preds: list[Frame], rng: random.Random,
             positions: list[int] | None = None) -> None:
    """Update in random batches of 1-4 frames in a random order; ``positions``: each frame's index in the set."""
    by_path = {p.image_path: p for p in preds}
    positions = list(range(len(gt))) if positions is None else positions
    order = list(range(len(gt)))
    rng.shuffle(order)
    i = 0
    while i < len(order):
        n = rng.randint(1, 4)
        batch = [gt[k] for k in order[i:i + n]]
        metric.update([by_path[f.image_path] for f in batch if f.image_path in by_path], batch,
                      indexes=[positions[k] for k in order[i:i + n]])
        i += n


def test_batches_equal_one_offline_call(shared_fixtures):
    cases = _all_cases(shared_fixtures)
    assert {name.split("/")[0] for name, _, _ in cases} == {"culane", "llamas", "tusimple"}
    rng = random.Random(0)
    for name, gt, preds in cases:
        bench = name.split("/")[0]
        metric = LaneMetric(bench, **_params(name))
        _batched(metric, gt, preds, rng)
        offline = lanebench.evaluate(bench, gt, preds, **_params(name))
        assert _same(metric.compute(), offline.metrics()), name
        assert metric.result().summary_rows() == offline.summary_rows() or _same(
            metric.result().summary_rows(), offline.summary_rows()), name
        metric.reset()
        with pytest.raises(ValueError, match="before any update"), pytest.warns(UserWarning, match="before the"):
            metric.compute()


def test_plain_lanes_and_unknown_benchmark():
    gt = [Frame("a/1.jpg", (590, 1640), [[(500, 580), (700, 300)]])]
    m = LaneMetric("culane")
    m.update({"/a/1.jpg": [[(500, 580), (700, 300)]]}, gt)
    assert m.compute()["groups"]["total"]["0.5"]["tp"] == 1
    with pytest.raises(ValueError, match="unknown benchmark 'kitti'"):
        LaneMetric("kitti")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rank_main(rank: int, world: int, port: int, fixtures: str, out: str) -> None:
    import torch.distributed as dist

    os.environ.update({"MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port)})
    dist.init_process_group("gloo", rank=rank, world_size=world)
    try:
        report = {}
        for k, (name, gt, preds) in enumerate(_all_cases(Path(fixtures))):
            rng = random.Random(1000 + k)  # the same split on both ranks
            zero = [rng.random() < 0.5 if k % 3 else False for _ in gt]  # k % 3 == 0: rank 1 gets everything
            mine = [i for i in range(len(gt)) if zero[i] == (rank == 0)]
            metric = LaneMetric(name.split("/")[0], **_params(name))
            if mine:  # a rank without a frame never calls update: its state is empty
                _batched(metric, [gt[i] for i in mine], preds, random.Random(rank), positions=mine)
            report[name] = json.loads(json.dumps(metric.compute(), default=str))
        Path(out, f"rank{rank}.json").write_text(json.dumps(report), encoding="utf-8")
    finally:
        dist.destroy_process_group()


@pytest.mark.slow
def test_ddp_two_gloo_ranks_equal_one_offline_call(shared_fixtures, tmp_path):
    import torch.multiprocessing as mp

    mp.spawn(_rank_main, args=(2, _free_port(), str(shared_fixtures), str(tmp_path)), nprocs=2, join=True)
    ranks = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in range(2)]
    cases = _all_cases(shared_fixtures)
    assert set(ranks[0]) == {name for name, _, _ in cases}
    for name, gt, preds in cases:
        offline = json.loads(json.dumps(lanebench.evaluate(name.split("/")[0], gt, preds,
                                                           **_params(name)).metrics(), default=str))
        assert ranks[0][name] == offline, name
        assert ranks[1][name] == offline, name
