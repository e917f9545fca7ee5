"""lanebench.outputs: the one output writer (atomic, no link following, cleanup on failure, disk-full message)."""

from __future__ import annotations

import errno
import os
import re
from pathlib import Path

import pytest

from lanebench.errors import LaneFormatError
from lanebench.outputs import OutputError, make_dirs, open_output, safe_join, write_bytes, write_text


def _no_temps(folder):
    return [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]


def test_write_text_replaces_content_atomically(tmp_path):
    target = tmp_path / "res.csv"
    write_text(target, "old\n")
    write_text(target, "new\n")
    assert target.read_text() == "new\n"
    assert _no_temps(tmp_path) == []


def test_symlink_at_destination_is_replaced_not_followed(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    link = tmp_path / "out.json"
    link.symlink_to(victim)
    write_text(link, "{}\n")
    assert victim.read_text() == "precious\n"
    assert not link.is_symlink() and link.read_text() == "{}\n"


def test_failure_in_body_keeps_old_file_and_removes_temp(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old\n")
    with pytest.raises(RuntimeError), open_output(target) as fh:
        fh.write("half")
        raise RuntimeError("boom")
    assert target.read_text() == "old\n"
    assert _no_temps(tmp_path) == []


def test_disk_full_names_the_final_file_and_leaves_nothing(tmp_path, monkeypatch):
    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    target = tmp_path / "res.csv"
    with pytest.raises(OutputError) as info:
        write_bytes(target, b"x" * 100)
    assert str(info.value) == f"{target}: cannot write: disk full (no space left on device)"
    assert info.value.errno == errno.ENOSPC
    assert not target.exists() and _no_temps(tmp_path) == []


def test_missing_folder_is_an_output_error(tmp_path):
    with pytest.raises(OutputError, match="no such file or directory"):
        write_text(tmp_path / "nope" / "a.txt", "x")


def test_new_file_gets_readable_permissions_and_replaced_file_keeps_its_own(tmp_path):
    new = tmp_path / "new.txt"
    write_text(new, "x")
    assert new.stat().st_mode & 0o777 == 0o644
    old = tmp_path / "old.txt"
    old.write_text("x")
    old.chmod(0o600)
    write_text(old, "y")
    assert old.stat().st_mode & 0o777 == 0o600


@pytest.mark.parametrize("bad", ["../evil.txt", "a/../../evil.txt", "/etc/passwd", "C:\\x", "\\\\srv\\x",
                                 "a\x00b", "."])
def test_safe_join_refuses_paths_leaving_the_folder(tmp_path, bad):
    with pytest.raises(LaneFormatError, match="list.txt:7:"):
        safe_join(tmp_path, bad, source="list.txt", line=7)


def test_make_dirs_refuses_a_planted_link(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    root = tmp_path / "out"
    root.mkdir()
    (root / "driver_1").symlink_to(outside)
    with pytest.raises(OutputError, match="symbolic link"):
        make_dirs(root, root / "driver_1" / "sub")
    assert list(outside.iterdir()) == []
    assert make_dirs(root, root / "driver_2" / "sub").is_dir()


# ---------------------------------------------------------------------------------------------------------------
# the class, not the instances: no module writes an output file by any other way than lanebench.outputs

_RAW_WRITES = [
    re.compile(r"""\bopen\([^)]*,\s*(mode\s*=\s*)?["'][wax]b?\+?["']"""),  # open(path, "w"/"wb"/"a"/"x"...)
    re.compile(r"\.write_(text|bytes)\("),  # Path.write_text / write_bytes
    re.compile(r"\bos\.(replace|rename)\("),
    re.compile(r"\bshutil\.(copy|copyfile|copy2|move)\("),
    re.compile(r"\b(np|numpy)\.(save|savez|savez_compressed)\((?!fh\b)"),
    re.compile(r"\btorch\.save\([^,]+,(?!\s*fh\b)"),
    re.compile(r"\bcv2\.imwrite\("),
    re.compile(r"\.savefig\((?!fh\b)"),
    re.compile(r"\.to_(csv|json|parquet)\(\s*[\w.]+\s*[,)]"),  # pandas writing to a path
]
# (file, text on the line): writes that are not outputs of a command
_ALLOWED = {
    ("lanebench/outputs.py", "os.replace(tmp, final)"),
    ("lanebench/locks.py", 'open(path, "a+b")'),  # the advisory lock file: opened, never written
    ("baselines/laneaf/trainer.py", 'open(self.metrics_path, "a"'),  # one JSON line appended per step (a log)
    ("lanebench/cache/shards.py", 'with open(tmp, "wb") as fh:'),  # the SIGKILL test hook's half-written temp
}


def _package_sources():
    import lanebench

    repo = Path(lanebench.__file__).resolve().parents[1]
    for folder in ("lanebench", "converters", "evaluators", "baselines"):
        for path in sorted((repo / folder).rglob("*.py")):
            yield repo, path


def test_every_output_goes_through_lanebench_outputs():
    offenders = []
    for repo, path in _package_sources():
        rel = path.relative_to(repo).as_posix()
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            code = line.split("#", 1)[0] if not line.lstrip().startswith((">>>", "...")) else ""
            if any(p.search(code) for p in _RAW_WRITES) and not any(f == rel and t in line for f, t in _ALLOWED):
                offenders.append(f"{rel}:{n}: {line.strip()}")
    assert not offenders, "write through lanebench.outputs (open_output / write_text / write_bytes):\n" + \
        "\n".join(offenders)
