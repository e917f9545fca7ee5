"""The README's "A 5-minute tour", run as written: every ```sh block of the section, in order, in an empty folder
(a quick configuration by design: 42 synthetic frames, one training epoch), so the tour cannot drift from the
commands again."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


def tour_blocks() -> list[str]:
    """The ```sh blocks of the tour, in order (```text blocks are templates with placeholders, not run)."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split("## A 5-minute tour", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```sh\n(.*?)```", section, flags=re.S)


def test_tour_has_the_steps():
    script = "\n".join(tour_blocks())
    for step in ("lanebench synth", "lanebench convert", "lanebench info", "lanebench cache build",
                 "lanebench train", "lanebench predict", "lanebench evaluate", "lanebench table", "lanebench show"):
        assert step in script, step


def test_tour_runs_as_written(tmp_path):
    bin_dir = Path(sys.executable).parent
    if not (bin_dir / "lanebench").exists() or shutil.which("bash") is None:
        pytest.skip("needs bash and the lanebench script next to the interpreter (an installed environment)")
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}"}
    env.pop("LANEBENCH_DEBUG", None)
    log = []
    for k, block in enumerate(tour_blocks(), start=1):
        proc = subprocess.run(["bash", "-e", "-c", block], cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=900)
        log.append(f"--- block {k}\n{block}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
        assert proc.returncode == 0, "\n".join(log)
    assert (tmp_path / "runs" / "synth_small" / "checkpoints" / "best.pt").is_file()
    assert any((tmp_path / "pred").rglob("*.lines.txt"))
    assert (tmp_path / "culane.json").is_file() and (tmp_path / "culane_frames.jsonl").is_file()
    assert (tmp_path / "pictures" / "worst_frames.png").is_file()
