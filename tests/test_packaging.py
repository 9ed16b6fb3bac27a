"""The package installs as a wheel: its bundled scenarios and sweeps travel inside it.

The wheel is built offline from a copy of the sources with this venv's setuptools, installed
into a fresh venv, and run from another folder, so what is imported there is the installed
copy, never the source tree.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from slung_drake.scenario import bundled_scenarios
from slung_drake.sweep.spec import bundled_sweeps

ROOT = Path(__file__).resolve().parent.parent
#: What the build reads (pyproject.toml names README.md as the long description).
SOURCES = ("pyproject.toml", "README.md", "slung_drake", "scenarios", "sweeps")
SCENARIO_FILES = sorted(p.name for p in (ROOT / "scenarios").glob("*.toml"))
SWEEP_FILES = sorted(p.name for p in (ROOT / "sweeps").glob("*.toml"))

# Run inside the fresh venv: where the package, each bundled scenario and sweep were found.
PROBE = """
import json, slung_drake
from slung_drake.scenario import bundled_scenarios, load_scenario
from slung_drake.sweep.spec import bundled_sweeps, load_sweep
print(json.dumps({"module": slung_drake.__file__,
                  "scenarios": {n: str(load_scenario(p).path)
                                for n, p in bundled_scenarios().items()},
                  "sweeps": {n: str(load_sweep(p).path) for n, p in bundled_sweeps().items()}}))
"""


def _run(*command: str | Path, cwd: Path | None = None) -> str:
    """Run a command (no PYTHONPATH, so nothing leaks in from here); its stdout."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([str(c) for c in command], capture_output=True, text=True, cwd=cwd,
                          env=env)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wheel, built offline from a copy of the sources (the work tree gets no build/)."""
    source = tmp_path_factory.mktemp("source")
    for name in SOURCES:
        origin = ROOT / name
        if origin.is_dir():
            shutil.copytree(origin, source / name,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(origin, source / name)
    dist = tmp_path_factory.mktemp("dist")
    _run(sys.executable, "-m", "pip", "wheel", source, "--no-deps", "--no-build-isolation",
         "--no-index", "-q", "-w", dist)
    (built,) = dist.glob("*.whl")
    return built


def test_the_wheel_holds_every_package_and_the_scenario_and_sweep_files(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    assert len(SCENARIO_FILES) == 16 and len(SWEEP_FILES) == 5  # 4 + wind_gust_estimated,
    # model_mismatch, load_toss, team_lift, team_plate, team_box_gust, team_figure_eight(_fast),
    # team_rated_cables, forest, window, warehouse;
    # load, gust, model and team robustness, identification_class
    assert {f"slung_drake/scenarios/{name}" for name in SCENARIO_FILES} <= names
    assert {f"slung_drake/sweeps/{name}" for name in SWEEP_FILES} <= names
    packages = {p.relative_to(ROOT).as_posix() for p in (ROOT / "slung_drake").rglob("__init__.py")}
    assert packages <= names  # pyproject.toml lists the packages: none may be forgotten


def test_an_installed_wheel_lists_and_loads_the_bundled_scenarios_and_sweeps(
        wheel: Path, tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    _run(sys.executable, "-m", "venv", "--without-pip", venv)
    python = venv / "bin" / "python"
    site = Path(_run(python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])")
                .strip())
    # Drake, numpy and matplotlib come from this venv (fast and offline): its site-packages is
    # appended after the fresh one, and as a plain path, so its .pth files (the editable
    # install's import hook into the source tree) are not run.
    (site / "this_venv.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run(sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "--no-index",
         "-q", wheel)

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    listed = _run(venv / "bin" / "slung-drake", "list", cwd=elsewhere).splitlines()
    assert sorted(line.split()[0] for line in listed) == [n.removesuffix(".toml")
                                                        for n in SCENARIO_FILES]
    found = json.loads(_run(python, "-c", PROBE, cwd=elsewhere))
    assert Path(found["module"]).is_relative_to(venv)
    assert sorted(Path(p).name for p in found["scenarios"].values()) == SCENARIO_FILES
    assert all(Path(p).is_relative_to(venv) for p in found["scenarios"].values())
    assert sorted(Path(p).name for p in found["sweeps"].values()) == SWEEP_FILES
    assert all(Path(p).is_relative_to(venv) for p in found["sweeps"].values())


def test_the_editable_install_finds_the_source_trees_scenarios_and_sweeps() -> None:
    assert {path.parent for path in bundled_scenarios().values()} == {ROOT / "scenarios"}
    assert {path.parent for path in bundled_sweeps().values()} == {ROOT / "sweeps"}
