"""``lanebench train``: configs by name (``--list-configs``), ``--help`` after CONFIG, the torch thread choice."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from lanebench.baselines.laneaf.config import resolve_config, shipped_configs
from lanebench.cli import main
from lanebench.threads import auto_threads

REPO = Path(__file__).resolve().parents[1]


def _config(capsys, *argv: str) -> dict:
    assert main(["train", *argv, "--print-config"]) == 0
    return json.loads(capsys.readouterr().out)


def test_shipped_configs_are_the_package_folder():
    names = shipped_configs()
    on_disk = sorted(p.stem for p in (REPO / "baselines" / "laneaf" / "configs").glob("*.toml"))
    assert sorted(names) == on_disk and "synth_small" in names
    assert all(p.is_file() for p in names.values())


def test_list_configs(capsys):
    assert main(["train", "--list-configs"]) == 0
    out = capsys.readouterr().out
    for name, path in shipped_configs().items():
        assert f"\n{name} " in f"\n{out}" and str(path) in out
    assert "A small LaneAF that trains on 2 CPU cores in minutes" in out


@pytest.mark.parametrize("name", ["synth_small", "synth_small.toml"])
def test_config_by_name_is_the_shipped_file(capsys, name):
    by_name = _config(capsys, name, "--threads", "1")
    by_path = _config(capsys, str(REPO / "baselines" / "laneaf" / "configs" / "synth_small.toml"), "--threads", "1")
    assert by_name == by_path and by_name["model"]["name"] == "enet-small"


def test_a_file_wins_over_a_shipped_name(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    Path("synth_small.toml").write_text("[optim]\nepochs = 3\n", encoding="utf-8")
    assert _config(capsys, "synth_small.toml", "--threads", "1")["optim"]["epochs"] == 3
    assert resolve_config("synth_small") == shipped_configs()["synth_small"]  # a bare name without the file


def test_unknown_config_names_the_shipped_ones(capsys):
    assert main(["train", "no_such_config"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no_such_config" in err and "synth_small" in err and "--list-configs" in err
    with pytest.raises(FileNotFoundError):  # a path is never swapped for a shipped file of the same name
        resolve_config("elsewhere/synth_small.toml")


def test_no_config_is_a_usage_error(capsys):
    assert main(["train"]) == 2
    assert "--list-configs" in capsys.readouterr().err


@pytest.mark.parametrize("extra", [[], ["--epochs", "2"]])
def test_help_after_config(capsys, extra):
    assert main(["train", "synth_small", *extra, "--help"]) == 0
    assert "--list-configs" in capsys.readouterr().out


def test_threads_follow_the_load(monkeypatch, capsys):
    monkeypatch.setattr(os, "cpu_count", lambda: 8)
    monkeypatch.setattr(os, "getloadavg", lambda: (5.2, 0.0, 0.0))
    assert auto_threads() == 3
    assert _config(capsys, "defaults")["run"]["threads"] == 3
    assert _config(capsys, "defaults", "--nproc", "3")["run"]["threads"] == 1  # 3 free cores over 3 processes
    monkeypatch.setattr(os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert _config(capsys, "defaults")["run"]["threads"] == 8
    assert _config(capsys, "defaults", "--nproc", "2")["run"]["threads"] == 4


def test_threads_option_and_config_key(monkeypatch, capsys):
    monkeypatch.setattr(os, "cpu_count", lambda: 8)
    monkeypatch.setattr(os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert _config(capsys, "defaults", "--threads", "5")["run"]["threads"] == 5
    assert _config(capsys, "defaults", "--threads=2")["run"]["threads"] == 2
    assert _config(capsys, "defaults", "--run.threads", "6")["run"]["threads"] == 6  # a config's own choice stays
    assert _config(capsys, "defaults", "--run.threads", "6", "--threads", "2")["run"]["threads"] == 2
    assert main(["train", "defaults", "--threads", "0", "--print-config"]) == 2
    assert "positive integer" in capsys.readouterr().err
