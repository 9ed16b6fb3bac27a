"""The package's layout is its architecture (docs/architecture.md): layers that import only
downward, no import circle anywhere, a handful of modules at the top.

``make test`` runs ``lint-imports`` on pyproject.toml's contracts; these tests check what the
contracts cannot say (circles between modules of one package, the counts, each folder's
docstring) and that the layers contract really fails on an upward import.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "slung_drake"


@pytest.fixture(scope="module")
def graph() -> grimp.ImportGraph:
    # Every import counts: those inside functions and those made only for type checking.
    return grimp.build_graph("slung_drake", cache_dir=None)


def test_no_module_imports_itself_back(graph: grimp.ImportGraph) -> None:
    """No circle of module-level imports, within a package too: for every direct import
    a -> b there is no chain b -> ... -> a."""
    circles = []
    for importer in sorted(graph.modules):
        for imported in sorted(graph.find_modules_directly_imported_by(importer)):
            chain = graph.find_shortest_chain(importer=imported, imported=importer)
            if chain is not None:
                circles.append(" -> ".join((importer, *chain)))
    assert circles == []


def test_few_modules_at_the_top_and_folders_by_concern() -> None:
    modules = sorted(p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__")
    folders = sorted(p.parent.name for p in PACKAGE.glob("*/__init__.py"))
    assert len(modules) <= 8, modules
    assert len(folders) >= 5, folders


def test_every_folder_says_what_lives_there_and_what_it_may_import() -> None:
    for init in PACKAGE.rglob("__init__.py"):
        if "__pycache__" in init.parts:
            continue
        docstring = ast.get_docstring(ast.parse(init.read_text()))
        assert docstring, f"{init.relative_to(ROOT)} has no docstring"
        if init.parent != PACKAGE and init.parent.parent == PACKAGE:
            assert "import" in docstring.lower(), f"{init.relative_to(ROOT)}: what may it import?"


def test_every_subpackage_is_in_the_wheel() -> None:
    """``[tool.setuptools] packages`` lists every folder of the package (the wheel test
    builds from that list)."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = set(config["tool"]["setuptools"]["packages"])
    found = {".".join(init.parent.relative_to(ROOT).parts)
             for init in PACKAGE.rglob("__init__.py") if "__pycache__" not in init.parts}
    assert found <= listed, found - listed


def test_every_top_level_module_and_folder_is_in_a_layer() -> None:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    layers = next(c for c in config["tool"]["importlinter"]["contracts"] if c["type"] == "layers")
    named = {name.strip() for layer in layers["layers"] for name in layer.split("|")}
    present = ({p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
               | {p.parent.name for p in PACKAGE.glob("*/__init__.py")})
    assert layers["exhaustive"] and present == named


def _lint_copy(tmp_path: Path, edit: tuple[str, str] | None) -> subprocess.CompletedProcess:
    """``lint-imports`` on a scratch copy of the package, ``edit`` = (file, line appended)."""
    shutil.copytree(PACKAGE, tmp_path / "slung_drake",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    if edit is not None:
        path = tmp_path / "slung_drake" / edit[0]
        path.write_text(path.read_text() + edit[1] + "\n")
    lint = Path(sys.executable).with_name("lint-imports")
    return subprocess.run([str(lint), "--no-cache"], cwd=tmp_path, capture_output=True,
                          text=True, env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"})


@pytest.mark.parametrize("edit, broken", [
    (None, None),
    # a model reaching up to the metrics
    (("physics/aero.py", "from slung_drake.simulation import metrics  # noqa"), "Layers"),
    # a block reaching up to the file format, only while type checking
    (("systems/mixer.py", "if False:\n    from slung_drake import scenario  # noqa"), "Layers"),
    # a block taking a Scenario: the one upward-free import the layers allow but must not
    (("systems/lqr.py", "from slung_drake.params.scenario import Scenario  # noqa"),
     "never a Scenario"),
    # two independent siblings
    (("control/allocation.py", "from slung_drake.estimation import kalman  # noqa"), "Layers"),
])
def test_the_contracts_fail_on_a_forbidden_import(tmp_path: Path, edit, broken) -> None:
    result = _lint_copy(tmp_path, edit)
    if broken is None:
        assert result.returncode == 0, result.stdout + result.stderr
        return
    assert result.returncode != 0
    line = next(line for line in result.stdout.splitlines() if "BROKEN" in line)
    assert broken in line, result.stdout
