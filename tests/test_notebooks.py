"""The notebooks run top to bottom (short durations), so they cannot rot, and are committed
executed, so that their tables and figures show to someone browsing the repository.

Each code cell is executed in order in one namespace, as a kernel would; IPython magics are not
used in these notebooks. ``SLUNG_DRAKE_NOTEBOOK_DURATION`` shortens every simulation. The
committed outputs come from ``make docs`` (``python -m slung_drake.report.docs notebooks``), which
runs them at full length in a kernel.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from worked_example import worked_example

from slung_drake import controllers

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))


def code_cells(path: Path) -> list[str]:
    cells = json.loads(path.read_text())["cells"]
    return ["".join(c["source"]) for c in cells if c["cell_type"] == "code"]


def test_the_walkthroughs_exist() -> None:
    assert {p.stem for p in NOTEBOOKS} == {"build_and_simulate", "nmpc_vs_lqr", "estimation",
                                           "your_controller", "team_transport", "planning"}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(path: Path, tmp_path: Path, monkeypatch) -> None:
    matplotlib.use("Agg")
    # A notebook may register a controller: this process's registry is put back afterwards.
    monkeypatch.setattr(controllers, "_REGISTRY", dict(controllers.registry()))
    monkeypatch.setenv("SLUNG_DRAKE_NOTEBOOK_DURATION", "0.8")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__main__"}
    for k, source in enumerate(code_cells(path)):
        assert not any(line.lstrip().startswith(("%", "!")) for line in source.splitlines())
        exec(compile(source, f"{path.name}[cell {k}]", "exec"), namespace)
    assert namespace["DURATION"] == 0.8
    CHECKS[path.stem](namespace)
    import matplotlib.pyplot as plt
    plt.close("all")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_is_committed_with_its_outputs(path: Path) -> None:
    cells = [c for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code"]
    # Executed top to bottom in one kernel, without an error, every cell showing something.
    assert [c["execution_count"] for c in cells] == list(range(1, len(cells) + 1))
    outputs = [o for c in cells for o in c["outputs"]]
    assert all(c["outputs"] for c in cells)
    assert not [o for o in outputs if o["output_type"] == "error"]
    # One picture per figure the notebook shows.
    shown = sum("".join(c["source"]).count("plt.show()") for c in cells)
    pictures = [o for o in outputs if "image/png" in o.get("data", {})]
    assert shown > 0 and len(pictures) == shown


def _check_build(ns: dict) -> None:
    # The hover trim shown in the notebook is exact (see tests/test_quadrotor.py) ...
    assert abs(ns["xdot"]).max() < 1e-9
    # ... and the closed loop really flew for the requested duration.
    assert abs(ns["result"].time[-1] - 0.8) < 1e-9


def _check_compare(ns: dict) -> None:
    assert set(ns["runs"]) == {"nmpc", "lqr"}
    assert all(p.stat().st_size > 10_000 for p in ns["paths"])


def _check_estimation(ns: dict) -> None:
    assert {case for case, _ in ns["runs"]} == {"perfect", "perfect, offset-free",
                                               "estimated, offset-free"}
    for (case, _), run in ns["runs"].items():
        # Only estimated feedback has an estimate to compare with the true state.
        has_estimate = run.metrics["estimation_rmse_swing_m"] is not None
        assert has_estimate == (case == "estimated, offset-free")


def _check_your_controller(ns: dict) -> None:
    # The plug-in is registered in the process and flew beside the built-ins, to the end.
    assert controllers.entry("swing_pd").origin == "this process"
    assert list(ns["runs"]) == ["swing_pd", "lqr", "geometric"]
    assert all(not run.stopped and abs(run.result.time[-1] - 0.8) < 1e-9
               for run in ns["runs"].values())
    assert all(p.stat().st_size > 10_000 for p in ns["paths"])


def test_the_plug_in_notebook_writes_the_worked_example_word_for_word() -> None:
    """The notebook's controller cell starts with the worked example of docs/controllers.md
    (then registers it), which tests/test_controller_contract.py runs as a third-party
    package: one text, three uses."""
    cells = code_cells(Path(__file__).resolve().parent.parent / "notebooks"
                       / "your_controller.ipynb")
    assert any(cell.startswith(worked_example()) for cell in cells)


def _check_team(ns: dict) -> None:
    # The payload block holds the hover statics, and the diagram wired by hand flew the
    # bundled flight: the same payload trajectory as fly_team's (checked in the notebook).
    np.testing.assert_allclose(ns["statics"], ns["tension"], rtol=1e-9)
    assert abs(ns["t"][-1] - 0.8) < 1e-9 and not ns["run"].stopped
    assert len(ns["blocks"]) == 3 * 3 + 3
    assert all(p.stat().st_size > 10_000 for p in ns["paths"])


def _check_planning(ns: dict) -> None:
    # The flatness check recomputed in the notebook is the plan's own, inside Table 1 ...
    for key, value in ns["recomputed"].items():
        assert abs(value - ns["plan"].checks[key]) < 1e-9, key
    assert ns["recomputed"]["max_pitch_rate"] <= ns["bounds"]["max_pitch_rate"]
    # ... and both controllers flew the course to the requested end, untouched.
    assert list(ns["runs"]) == ["geometric", "nmpc"]
    for run in ns["runs"].values():
        assert not run.stopped and abs(run.result.time[-1] - 0.8) < 1e-9
        assert run.metrics["collision_s"] is None and run.metrics["min_clearance_m"] > 0
        assert run.metrics["plan_duration_s"] == ns["plan"].duration
    assert all(p.stat().st_size > 10_000 for p in ns["paths"])


CHECKS = {"build_and_simulate": _check_build, "nmpc_vs_lqr": _check_compare,
          "estimation": _check_estimation, "your_controller": _check_your_controller,
          "team_transport": _check_team, "planning": _check_planning}
