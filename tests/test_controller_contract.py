"""The controller platform: every registered controller keeps the contract
(docs/controllers.md), the worked example of that page flies from a third-party package
registered only by its entry point, and bad plug-ins or names are refused in one line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from worked_example import worked_example

import slung_drake
from slung_drake import controllers as registry
from slung_drake.control.reference import FLAT_REFERENCE_SIZE, ConstantReference, ReferenceSource
from slung_drake.layouts import NUM_INPUTS, PredictionState
from slung_drake.physics.dynamics import PredictionModel
from slung_drake.scenario import load_scenario, resolve_scenario
from slung_drake.simulation.flight import build_controller, fly
from slung_drake.simulation.wiring import connect_reference, require_controller_ports

#: every registered controller (plug-ins installed here included) and the worked example
NAMES = (*registry.names(), "swing_pd")


@pytest.fixture(scope="module")
def scenario1():
    return load_scenario(resolve_scenario("load_displacement"))


@pytest.fixture(scope="module", autouse=True)
def worked_example_registered():
    """The worked example of docs/controllers.md registered for this module's tests only."""
    saved = dict(registry.registry())
    namespace: dict = {}
    exec(compile(worked_example(), "swing_pd", "exec"), namespace)  # noqa: S102
    registry.register("swing_pd", namespace["swing_pd"])
    yield namespace["swing_pd"]
    registry._REGISTRY = saved


def test_the_builtin_controllers_are_registered_and_listed(capsys) -> None:
    from slung_drake.cli import main

    assert {"nmpc", "lqr", "geometric"} <= set(NAMES)
    assert registry.DEFAULT_CONTROLLERS == ("nmpc", "lqr")
    assert main(["controllers"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[0] for line in lines] == list(registry.names())
    assert all(line.split()[1] == "built-in" for line in lines
               if line.split()[0] in ("nmpc", "lqr", "geometric"))


@pytest.mark.parametrize("name", NAMES)
def test_ports_sizes_and_capabilities(scenario1, name: str) -> None:
    found = registry.entry(name)
    controller = build_controller(name, scenario1)
    preview = require_controller_ports(controller)  # the wiring's own check
    assert controller.GetInputPort(PredictionState.PORT).size() == PredictionState.SIZE
    assert controller.GetOutputPort("u").size() == NUM_INPUTS
    sizes = {"reference": PredictionState.SIZE, "flat_reference": FLAT_REFERENCE_SIZE,
             "reference_preview": None if preview is None else preview.size}
    for port, size in sizes.items():
        if controller.HasInputPort(port):
            assert controller.GetInputPort(port).size() == size, port
    assert controller.HasOutputPort("solve_time") == found.solve_times
    assert (controller.HasOutputPort("failures")
            and controller.HasOutputPort("suboptimal")) == found.failures
    assert controller.HasOutputPort("predicted_states") == found.plans
    if found.disturbance:  # built for an offset-free scenario, it reads the disturbance
        offset_free = load_scenario(resolve_scenario("wind_gust_estimated"))
        assert offset_free.offset_free
        assert build_controller(name, offset_free).HasInputPort("disturbance")


@pytest.mark.parametrize("name", NAMES)
def test_hover_state_and_reference_give_the_hover_input(scenario1, name: str) -> None:
    controller = build_controller(name, scenario1)
    model = PredictionModel.from_params(scenario1.vehicle, scenario1.believed_load,
                                        scenario1.environment)
    hover = model.hover_state(scenario1.reference.position)
    builder = DiagramBuilder()
    builder.AddSystem(controller)
    flat = (scenario1.believed_load.cable_length if controller.HasInputPort("flat_reference")
            else None)
    source = builder.AddSystem(ReferenceSource(ConstantReference(hover),
                                               require_controller_ports(controller), flat))
    state = builder.AddSystem(ConstantVectorSource(hover))
    builder.Connect(state.get_output_port(), controller.GetInputPort(PredictionState.PORT))
    connect_reference(builder, source, controller)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(1e-3)  # past every controller's first periodic update (at t = 0)
    u = controller.GetOutputPort("u").Eval(
        controller.GetMyContextFromRoot(simulator.get_context()))
    # The hover input is (0, 0, -(M + m) g) = -53.955 N; 1e-9 is ~1e4 round-offs of it.
    np.testing.assert_allclose(u, model.hover_input(), rtol=0.0, atol=1e-9)


@pytest.mark.parametrize("name", NAMES)
def test_flies_scenario_1_for_5_s_inside_the_envelope(scenario1, name: str) -> None:
    run = fly(scenario1, name, duration=5.0, progress=False)
    assert run.stopped is None, run.stopped
    assert run.result.time[-1] == pytest.approx(5.0)
    assert np.all(np.isfinite(run.result["u"]))


# The worked example -----------------------------------------------------------------------
def test_the_worked_example_is_under_100_lines() -> None:
    assert len(worked_example().splitlines()) < 100


def _fake_distribution(site: Path, entry_point: str, module: str = "swing_pd") -> None:
    """A package 'installed' beside slung_drake: its module and a *.dist-info folder with
    METADATA and entry_points.txt, as pip would leave them (importlib.metadata finds it on
    sys.path); nothing in slung_drake changes."""
    site.mkdir(parents=True, exist_ok=True)
    (site / f"{module}.py").write_text(worked_example())
    info = site / "swing_pd-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: swing-pd\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[slung_drake.controllers]\n{entry_point}\n")


def _cli(site: Path, *argv: str, cwd: Path) -> subprocess.CompletedProcess:
    """``slung-drake ARGV`` in a fresh interpreter with ``site`` on its path."""
    package_root = Path(slung_drake.__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(package_root)]),
           "OPENBLAS_NUM_THREADS": "1"}
    code = "import sys; from slung_drake.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True,
                          env=env, cwd=cwd)


def test_a_third_party_controller_flies_by_its_entry_point_alone(tmp_path: Path) -> None:
    site = tmp_path / "site"
    _fake_distribution(site, "swing_pd = swing_pd:swing_pd")  # a bare factory
    listed = _cli(site, "controllers", cwd=tmp_path)
    assert listed.returncode == 0, listed.stderr
    (line,) = [x for x in listed.stdout.splitlines() if x.split()[0] == "swing_pd"]
    assert "plug-in swing-pd 0.1" in line and "cascaded PD with swing damping" in line
    out = tmp_path / "out"
    flown = _cli(site, "run", "load_displacement", "--controller", "swing_pd", "--no-plots",
                 "--no-replay", "--out", str(out), cwd=tmp_path)
    assert flown.returncode == 0, flown.stderr
    metrics = json.loads((out / "metrics.json").read_text())["swing_pd"]
    info = json.loads((out / "run_info.json").read_text())
    assert info["stopped"] == {"swing_pd": None}  # all 8 s of scenario 1
    # It damps the 1 m displacement: settled, no ground contact (measured: settles in 6.5 s).
    assert metrics["ground_contact_s"] is None and metrics["load_settling_s"] < 8.0
    assert (out / "signals_swing_pd.csv").is_file()


def test_a_colliding_plug_in_stops_the_cli_in_one_line(tmp_path: Path) -> None:
    site = tmp_path / "site"
    _fake_distribution(site, "lqr = swing_pd:swing_pd")
    proc = _cli(site, "run", "load_displacement", "--controller", "lqr", cwd=tmp_path)
    assert proc.returncode == 2
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith("slung-drake: error: controller 'lqr' (plug-in swing_pd:swing_pd) "
                           "collides with a built-in controller; allowed: a name not in ")
    assert not (tmp_path / "runs").exists()  # refused before anything was made or flown


@pytest.mark.parametrize("entry_point, says", [
    ("both = swing_pd:swing_pd", "collides with an alias"),
    ("Swing-PD = swing_pd:swing_pd", "is not allowed; allowed: a label of at most 32"),
    ("swing_pd = swing_pd:math", "allowed: a factory(scenario, **options) or a ControllerEntry"),
    ("swing_pd = no_such_module:f", "cannot be loaded: ModuleNotFoundError"),
])
def test_a_bad_plug_in_is_refused_in_one_line(tmp_path: Path, monkeypatch, entry_point: str,
                                              says: str) -> None:
    """The same distribution, read in this process (the CLI turns the error into exit 2)."""
    import importlib.metadata

    site = tmp_path / "site"
    _fake_distribution(site, entry_point)
    monkeypatch.syspath_prepend(str(site))
    points = importlib.metadata.distribution("swing-pd").entry_points
    monkeypatch.setattr(importlib.metadata, "entry_points", lambda group: points)
    with pytest.raises(registry.RegistryError) as refused:
        registry._load()
    message = str(refused.value)
    assert says in message and "\n" not in message


def test_register_in_process_checks_like_a_plug_in(worked_example_registered) -> None:
    found = registry.entry("swing_pd")
    assert found.origin == "this process" and found.factory is worked_example_registered
    assert found.colour in registry.PALETTE and found.label == "swing_pd"
    assert found.description.startswith("A cascaded PD with swing damping")
    for name in ("nmpc", "swing_pd", "both"):
        with pytest.raises(registry.RegistryError, match="collides"):
            registry.register(name, worked_example_registered)


@pytest.mark.parametrize("argv, says", [
    (["--controller", "pid"], "'pid' is not a registered controller; allowed: nmpc, lqr"),
    (["--controller", "lqr", "pid"], "'pid' is not a registered controller"),
])
def test_an_unknown_controller_is_refused_before_flying(tmp_path: Path, capsys, argv,
                                                       says: str) -> None:
    from slung_drake.cli import main

    assert main(["run", "load_displacement", *argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--controller" in err[0] and says in err[0]
    assert not (tmp_path / "o").exists()


def test_a_controller_without_the_input_a_scenario_needs_is_refused(tmp_path: Path,
                                                                     capsys) -> None:
    from slung_drake.cli import main

    assert main(["run", "wind_gust_estimated", "--controller", "geometric",
                 "--out", str(tmp_path / "o")]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "'geometric' has no 'disturbance' input" in line and "offset_free" in line
    assert "allowed: nmpc, lqr" in line


def test_several_controllers_and_both(tmp_path: Path, capsys) -> None:
    from slung_drake.cli import _chosen_controllers

    scenario = load_scenario(resolve_scenario("load_displacement"))
    assert _chosen_controllers(["both"], scenario) == scenario.controllers
    assert _chosen_controllers(["geometric", "both"], scenario) == (
        "geometric", *[c for c in scenario.controllers if c != "geometric"])
    assert _chosen_controllers(["lqr", "lqr"], scenario) == ("lqr",)


def test_a_scenario_file_listing_a_controller_without_the_input_it_needs_is_refused(
        tmp_path: Path) -> None:
    from slung_drake.scenario import ScenarioError

    path = tmp_path / "gust.toml"
    path.write_text('duration = 2.0\ncontrollers = ["geometric"]\n[reference]\nkind = "hover"\n'
                    "[estimator]\noffset_free = true\n")
    with pytest.raises(ScenarioError, match=r"controllers: controller 'geometric' has no "
                                            r"'disturbance' input"):
        load_scenario(path)
    path.write_text('duration = 2.0\ncontrollers = ["nmpc", "pid"]\n[reference]\nkind = "hover"\n')
    with pytest.raises(ScenarioError, match=r"controllers: .* allowed: a non-empty list of "
                                            r"distinct names from 'nmpc', 'lqr', 'geometric'"):
        load_scenario(path)
