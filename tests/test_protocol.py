"""Every result says how it was computed: ``Result.protocol``, the record and fingerprint in ``evaluate --json``,
and ``lanebench table`` refusing to mix protocols in a column (``--allow-mixed``) and printing them under it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import lanebench
from lanebench.cli import main
from lanebench.protocol import FINGERPRINT_FIELDS, Protocol


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("protocol")
    for name in ("culane", "tusimple", "llamas"):
        assert main(["synth", name, str(root / name), "--frames", "42" if name == "culane" else "12",
                     "--seed", "5"]) == 0
    return root


def test_fingerprint_covers_what_shapes_the_numbers():
    p = Protocol("culane", scorer="official", scorer_version="1", lane_width=30, image_size=(590, 1640),
                 iou_thresholds=(0.5,), split="test.txt", lanebench_version="0.1.0")
    assert p.fingerprint == p.replace(lanebench_version="9.9").fingerprint  # recorded, not compared
    for change in ({"lane_width": 15}, {"scorer": "laneatt"}, {"scorer_version": "2"}, {"split": "val.txt"},
                   {"image_size": (720, 1280)}, {"iou_thresholds": (0.75,)}, {"f1_formula": "clrnet"},
                   {"options": {"pt_thresh": 0.9}}):
        assert p.replace(**change).fingerprint != p.fingerprint, change
    assert set(FINGERPRINT_FIELDS) | {"lanebench_version"} == set(p.to_dict()) - {"fingerprint"}
    assert Protocol.from_dict(json.loads(json.dumps(p.to_dict()))) == p


def test_every_result_carries_its_protocol(data):
    culane = lanebench.read("culane", data / "culane", split="test")
    r = lanebench.evaluate("culane", culane, culane, iou_thresholds=(0.5, 0.75), width=20)
    assert (r.protocol.benchmark, r.protocol.scorer, r.protocol.lane_width, r.protocol.iou_thresholds,
            r.protocol.image_size) == ("culane", "official", 20, (0.5, 0.75), (590, 1640))
    ts = lanebench.read("tusimple", data / "tusimple", split="test")
    t = lanebench.evaluate("tusimple", ts, {f.image_path: f.lanes for f in ts}, pred_attrs={"run_time": 1.0})
    assert t.protocol.f1_formula == "rates" and t.protocol.options["pt_thresh"] == 0.85
    ll = lanebench.read("llamas", data / "llamas", split="valid")
    assert lanebench.evaluate("llamas", ll, ll).protocol.benchmark == "llamas"
    assert r.protocol.lanebench_version == lanebench.__version__


def _json(data: Path, out: Path, *extra: str) -> dict:
    which = [] if "--split-dir" in extra else ["--list", str(data / "culane" / "list" / "test.txt")]
    assert main(["evaluate", "culane", "--gt", f"{data / 'culane'}/", "--pred", f"{data / 'culane'}/", *which,
                 "--json", str(out), *extra]) == 0
    return json.loads(out.read_text())


def test_evaluate_json_records_the_protocol(data, tmp_path, capsys):
    doc = _json(data, tmp_path / "a.json")
    p = doc["protocol"]
    assert (p["benchmark"], p["scorer"], p["lane_width"], p["image_size"], p["iou_thresholds"], p["split"],
            p["lanebench_version"]) == ("culane", "official", 30, [590, 1640], [0.5], "test.txt", lanebench.__version__)
    assert p["scorer_version"] == doc["evaluator_version"] and len(p["fingerprint"]) == 12
    assert _json(data, tmp_path / "b.json", "--workers", "2")["protocol"]["fingerprint"] == p["fingerprint"]
    assert _json(data, tmp_path / "c.json", "--width", "15")["protocol"]["fingerprint"] != p["fingerprint"]
    capsys.readouterr()


def test_table_refuses_mixed_protocols_and_prints_them(data, tmp_path, capsys):
    split = ["--split-dir", str(data / "culane" / "list" / "test_split")]
    a, b, c = (tmp_path / n for n in ("a.json", "b.json", "c.json"))
    _json(data, a, *split)
    _json(data, b, *split, "--iou", "0.5:0.95:0.05")  # the 0.5 column of a 0.5:0.95 file compares with a 0.5 file
    _json(data, c, *split, "--width", "15")
    capsys.readouterr()
    assert main(["table", f"A={a}", f"B={b}"]) == 0
    out = capsys.readouterr().out
    fp = json.loads(a.read_text())["protocol"]["fingerprint"]
    assert f"protocol {fp}: culane: scorer official" in out and "lane width 30" in out and "(lanebench" in out
    assert out.count("protocol ") == 1
    assert main(["table", f"A={a}", f"C={c}"]) == 2
    err = capsys.readouterr().err
    assert "computed under 2 protocols" in err and "--allow-mixed" in err and "lane width 15" in err
    assert main(["table", f"A={a}", f"C={c}", "--allow-mixed", "--format", "latex"]) == 0
    out = capsys.readouterr().out
    assert out.count("% protocol ") == 2
    paper = tmp_path / "paper.json"
    paper.write_text(json.dumps({"benchmark": "culane", "method": "SCNN", "metrics": {"total_f1": 71.6}}))
    assert main(["table", f"A={a}", str(paper)]) == 0
    assert "no protocol recorded: SCNN" in capsys.readouterr().out
