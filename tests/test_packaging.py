"""Packaging: the wheel (LICENSE, configs, no setuptools warnings), a wheel install used from another folder, and
the strict editable install that survives Python started in the folder containing the clone.

Each test builds from a copy of the working tree (the files git tracks or would track) into a temporary venv whose
dependencies come from the running environment through a ``.pth`` file, so nothing is downloaded.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


def _run(argv: list[str], *, cwd: Path, check: bool = True) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV", "PIP_"))}
    proc = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    if check and proc.returncode:
        raise AssertionError(f"{argv} exited {proc.returncode}\n{proc.stdout}\n{proc.stderr}")
    return proc


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    """A copy of the working tree: what git tracks plus new files it does not ignore."""
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("needs a git checkout to know which files make the source tree")
    files = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                           capture_output=True, check=True).stdout.decode().split("\0")
    dst = tmp_path_factory.mktemp("src") / "lanebench"  # named as a clone usually is: the trap needs that name
    for name in filter(None, files):
        src = REPO / name
        if src.is_file():
            (dst / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / name)
    return dst


def _venv(path: Path) -> Path:
    """A fresh venv without pip whose site-packages also sees this environment's (the dependencies)."""
    venv.EnvBuilder(with_pip=False).create(path)
    py = path / "bin" / "python"
    purelib = _run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=path)
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    Path(purelib.stdout.strip(), "_lanebench_test_deps.pth").write_text("\n".join(sorted(deps)) + "\n")
    return py


def _pip(py: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return _run([sys.executable, "-m", "pip", "--python", str(py), "--disable-pip-version-check", "install",
                 "--no-deps", "--no-index", "--no-build-isolation", *args], cwd=cwd)


@pytest.fixture(scope="module")
def wheel(source, tmp_path_factory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("wheel")
    proc = _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-index", "--no-build-isolation", "-w",
                 str(out), str(source)], cwd=out)
    (whl,) = out.glob("lanebench-*.whl")
    return whl, proc.stdout + proc.stderr


def test_wheel_has_license_and_configs_and_builds_without_warnings(wheel):
    whl, log = wheel
    assert "Warning" not in log, log  # BuildBackendWarning / SetuptoolsDeprecationWarning of the old metadata
    with zipfile.ZipFile(whl) as z:
        names = set(z.namelist())
        meta = z.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
        license_file = next(n for n in names if n.endswith(".dist-info/licenses/LICENSE"))
        assert z.read(license_file) == (REPO / "LICENSE").read_bytes()
    assert "License-Expression: Apache-2.0" in meta and "License-File: LICENSE" in meta
    assert "Apache License" in (REPO / "LICENSE").read_text() and "Version 2.0, January 2004" in (
        REPO / "LICENSE").read_text()
    configs = {Path(n).name for n in names if n.startswith("lanebench/baselines/laneaf/configs/")}
    assert configs == {p.name for p in (REPO / "baselines" / "laneaf" / "configs").glob("*.toml")}
    recipes = {Path(n).name for n in names if n.startswith("lanebench/recipes/")}
    assert recipes == {p.name for p in (REPO / "lanebench" / "recipes").glob("*.toml")} and recipes


def test_wheel_install_works_from_another_folder(wheel, tmp_path):
    whl, _ = wheel
    py = _venv(tmp_path / "venv")
    _pip(py, str(whl), cwd=tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    cli = str(py.parent / "lanebench")
    out = _run([cli, "train", "synth_small", "--help"], cwd=elsewhere).stdout
    assert "--list-configs" in out
    listing = _run([cli, "train", "--list-configs"], cwd=elsewhere).stdout
    assert "synth_small" in listing and str(tmp_path / "venv") in listing  # the installed copy, not the clone
    cfg = _run([cli, "train", "synth_small", "--threads", "1", "--print-config"], cwd=elsewhere).stdout
    assert '"enet-small"' in cfg
    # the one-call API from the installed copy, on a synthetic set made by the installed CLI
    _run([cli, "synth", "culane", "data", "--frames", "42", "--seed", "0"], cwd=elsewhere)
    code = ("import lanebench; gt = lanebench.read('culane', 'data', split='test'); "
            "pred = {f.image_path: [[(x + 3, y) for x, y in lane] for lane in f.lanes] for f in gt}; "
            "row = lanebench.evaluate('culane', gt, pred).summary_rows()[0]; "
            "files = lanebench.evaluate('culane', 'data/', 'data/', list_file='data/list/test.txt'); "
            "print(lanebench.__file__); print(row['TP'], row['FN'], sum(f.num_lanes for f in gt)); "
            "print(files.summary_rows()[0]['FP'])")
    out = _run([str(py), "-c", code], cwd=elsewhere).stdout.splitlines()
    assert out[0].startswith(str(tmp_path / "venv"))  # the wheel's copy, not the clone's
    tp, fn, lanes = (int(v) for v in out[1].split())
    assert tp + fn == lanes and tp > 0 and out[2] == "0"
    recipes = _run([cli, "reproduce", "--list"], cwd=elsewhere).stdout
    assert "laneaf-dla34-culane" in recipes and "LaneAF (DLA-34), LLAMAS valid" in recipes


def _import_from(py: Path, folder: Path) -> subprocess.CompletedProcess[str]:
    code = ("import lanebench, lanebench.evaluators.culane as c; from lanebench import Frame; "
            "print(lanebench.__file__); print(c.__file__)")
    return _run([str(py), "-c", code], cwd=folder, check=False)


@pytest.mark.parametrize("mode", ["strict", "lenient"])
def test_editable_install_from_the_folder_holding_the_clone(source, tmp_path, mode):
    """setuptools' strict editable install (a link tree on sys.path; what ``make`` installs) imports the real package
    even when Python starts in the folder that holds a clone named ``lanebench``; the default hook (lenient, a plain
    ``pip install -e .``) loses to that folder, which Python imports as an empty namespace package: the README says
    so. From the clone's root and from any other folder both modes work."""
    py = _venv(tmp_path / "venv")
    _pip(py, "-e", str(source), "--config-settings", f"editable_mode={mode}", cwd=tmp_path)
    proc = _import_from(py, source.parent)
    if mode == "strict":
        assert proc.returncode == 0, proc.stderr
        package, culane = proc.stdout.splitlines()
        assert package.endswith(os.path.join("lanebench", "__init__.py"))
        assert culane == str(source / "evaluators" / "culane.py")  # the checkout's file, not a link-tree copy
    else:  # the trap of the default hook (README, "The embedded default and its limits")
        assert proc.returncode != 0 and "cannot import name 'Frame' from 'lanebench' (unknown location)" in proc.stderr
    for folder in (source, tmp_path):  # the clone's root (./lanebench is a real package there) and elsewhere
        proc = _import_from(py, folder)
        assert proc.returncode == 0, (folder, proc.stderr)
        assert proc.stdout.splitlines()[1] == str(source / "evaluators" / "culane.py")


def test_strict_editable_install_sees_modules_added_after_it(source, tmp_path):
    """The link tree holds the files that existed at install time; lanebench/__init__.py sends submodule imports to
    the checkout, so a module added later (in the package or a mapped folder) imports without a re-install."""
    py = _venv(tmp_path / "venv")
    _pip(py, "-e", str(source), "--config-settings", "editable_mode=strict", cwd=tmp_path)
    added = [source / "lanebench" / "_added_later.py", source / "converters" / "_added_later.py"]
    try:
        for path in added:
            path.write_text("VALUE = 7\n", encoding="utf-8")
        code = ("import lanebench._added_later as a, lanebench.converters._added_later as b; "
                "print(a.VALUE + b.VALUE, b.__file__)")
        for folder in (source.parent, source, tmp_path):
            proc = _run([str(py), "-c", code], cwd=folder, check=False)
            assert proc.returncode == 0, (folder, proc.stderr)
            assert proc.stdout.split() == ["14", str(added[1])]
    finally:
        for path in added:
            path.unlink()


def test_makefile_installs_strict():
    """``make`` installs the strict editable copy (the namespace trap above), for both of its install steps."""
    makefile = (REPO / "Makefile").read_text(encoding="utf-8")
    assert "EDITABLE := --config-settings editable_mode=strict" in makefile
    install = '$(QUIET_STRICT) $(PY) -m pip install --quiet --disable-pip-version-check $(EDITABLE) -e ".[dev,plot'
    assert makefile.count(install) == 2
