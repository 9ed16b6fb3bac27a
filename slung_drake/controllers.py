"""The controller registry: every top-level controller the toolbox can fly, by name.

A controller is any Drake system with the closed loop's controller ports
(:func:`slung_drake.simulation.wiring.require_controller_ports`; docs/controllers.md, "Writing a
controller"). The registry gives each one a name and what the rest of the package needs to
know about it, so that no other module names a controller:

* the scenario validator (``controllers = [...]``, and each entry's design check run when a
  file is read, e.g. the LQR's Riccati equation), the CLI (``--controller NAME``,
  ``slung-drake controllers``), ``compare``, sweeps, the plots' and the replay's colours and
  the runner (which outputs to log: solve times, failures, plans) read it;
* built-in entries are listed below; third-party packages add theirs through the entry-point
  group :data:`ENTRY_POINT_GROUP` (``slung_drake.controllers``). The entry point's object is
  either a :class:`ControllerEntry` or a bare factory ``factory(scenario, **options)``, whose
  label is its name, description the first line of its docstring and colour one of a fixed
  palette chosen from its name. A plug-in name that collides with a built-in, an alias
  (:data:`ALIASES`) or another plug-in, or that is not a simple label, is refused with one
  line (:class:`RegistryError`).

A scenario file without ``controllers`` flies :data:`DEFAULT_CONTROLLERS` (nmpc and lqr):
installing a plug-in does not change what an existing file flies.

Entry points are read once per process, at the first call that needs the registry; a Dask
worker reads its own, so a plug-in must be installed where the workers run (docs/sweeps.md).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from slung_drake.params.scenario import TeamScenario

if TYPE_CHECKING:
    from pydrake.systems.framework import System

    from slung_drake.params.scenario import Scenario
    from slung_drake.physics.team_model import TeamPredictionModel

__all__ = ["ControllerEntry", "RegistryError", "ENTRY_POINT_GROUP", "ALIASES",
           "DEFAULT_CONTROLLERS", "BUILTIN", "registry", "register", "entry", "names", "colour",
           "unknown_problem", "unsupported_problem", "team_names", "options_for", "PALETTE",
           "palette_colour"]

#: The entry-point group third-party controllers register in.
ENTRY_POINT_GROUP = "slung_drake.controllers"
#: Names that are not controllers: ``both`` = the scenario's own list (CLI ``--controller``).
ALIASES: tuple[str, ...] = ("both",)
#: What a scenario without ``controllers`` flies (the paper's pair).
DEFAULT_CONTROLLERS: tuple[str, ...] = ("nmpc", "lqr")
#: Colours a plug-in (or an unregistered name in a plot) gets, picked by a hash of its name.
PALETTE: tuple[str, ...] = ("#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#bcbd22")
_NAME = re.compile(r"[a-z][a-z0-9_-]{0,31}")
_NAME_RULE = ("a label of at most 32 lowercase ASCII letters, digits, '_', '-', starting "
              "with a letter")

Factory = Callable[..., "System"]


class RegistryError(ValueError):
    """A plug-in cannot be registered; the message is one line naming it and the rule."""


@dataclass(frozen=True)
class ControllerEntry:
    """One registered controller.

    ``factory(scenario, **options)`` builds the Drake system for a
    :class:`~slung_drake.scenario.Scenario` (designed on its ``believed_load``); ``options``
    are the names of the keyword options it takes (the CLI passes ``--solver`` as
    ``solver`` only to a controller that lists it). The capabilities tell the runner and the
    reports what the system offers beyond the contract's ports.
    """

    name: str
    factory: Factory
    label: str
    colour: str                 #: a matplotlib colour ("#rrggbb")
    description: str            #: one line
    options: tuple[str, ...] = ()
    #: has a ``"solve_time"`` output [s] and one periodic discrete update (logged, reported)
    solve_times: bool = False
    #: has cumulative ``"failures"`` and ``"suboptimal"`` outputs (logged, reported)
    failures: bool = False
    #: has a ``"predicted_states"`` output ((N + 1) * 12, node-major): plans drawn in the replay
    plans: bool = False
    #: can read the estimated ``"disturbance"`` (offset-free control, ``[estimator] offset_free``)
    disturbance: bool = False
    #: can read ``"load_parameters"`` (``[estimator] adaptive``)
    adaptive: bool = False
    #: built for a plan reference, has a ``"corridor"`` input the closed loop feeds from the
    #: plan's free boxes (docs/planning.md#the-corridor)
    corridor: bool = False
    #: why the scenario's settings give this controller no design (e.g. no Riccati solution),
    #: or None; run on every scenario file when it is read, whatever it lists
    design_problem: Callable[[Scenario], str | None] | None = None
    #: the paper's reported figures for this controller per scenario (``compare``)
    paper: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    #: scenarios where ``compare`` also flies it on the paper-era low-level loop
    paper_era: tuple[str, ...] = ()
    origin: str = "built-in"    #: "built-in", or the distribution that registered it
    #: ``team(scenario)`` builds the controller of a whole team for a
    #: :class:`~slung_drake.params.scenario.TeamScenario` (its ``team`` capability), or None
    team: Callable[[TeamScenario], System] | None = None

    @property
    def logs(self) -> bool:
        """Whether its diagnostic outputs are logged (``controller_logs``)."""
        return self.solve_times or self.failures or self.plans


# Built-in factories ---------------------------------------------------------------------------
def _adaptation(scenario: Scenario):
    from slung_drake.control.adaptation import AdaptationRule

    return AdaptationRule.of(scenario.estimator) if scenario.adaptive else None


def _lqr(scenario: Scenario) -> System:
    """The paper's LQR on the prediction model linearised at hover (adaptive if asked)."""
    from slung_drake.systems.lqr import AdaptiveLqrController, LqrController, design_lqr

    adaptation = _adaptation(scenario)
    load = scenario.believed_load
    if adaptation is not None:
        return AdaptiveLqrController(scenario.vehicle, load, scenario.environment,
                                     scenario.weights, adaptation, scenario.offset_free)
    return LqrController(design_lqr(scenario.vehicle, load, scenario.environment,
                                    scenario.weights), scenario.offset_free)


def _lqr_problem(scenario: Scenario) -> str | None:
    from slung_drake.systems.lqr import design_lqr

    try:
        design_lqr(scenario.vehicle, scenario.believed_load, scenario.environment,
                   scenario.weights)
    except ValueError as error:
        return str(error)
    return None


def _nmpc(scenario: Scenario, solver: str | None = None) -> System:
    """The paper's NMPC (``solver`` overrides the file's ``[nmpc] solver``)."""
    from slung_drake.systems.nmpc import NmpcController

    settings = (scenario.nmpc if solver is None
                else dataclasses.replace(scenario.nmpc, solver=solver))
    return NmpcController(scenario.vehicle, scenario.believed_load, scenario.environment,
                          settings, weights=scenario.weights, constraints=scenario.constraints,
                          offset_free=scenario.offset_free, adaptation=_adaptation(scenario),
                          corridor=_flies_corridor(scenario, settings.corridor))


def _flies_corridor(scenario: Scenario, enabled: bool) -> bool:
    """Whether the NMPC keeps to the plan's corridor: a plan reference, ``[nmpc] corridor``."""
    from slung_drake.params.course import PlanSpec

    return enabled and isinstance(scenario.reference, PlanSpec)


def _nmpc_problem(scenario: Scenario) -> str | None:
    from slung_drake.control.nmpc import SlungLoadOcp
    from slung_drake.physics.dynamics import PredictionModel
    from slung_drake.systems.nmpc import CORRIDOR_SOLVERS

    if (_flies_corridor(scenario, scenario.nmpc.corridor)
            and scenario.nmpc.solver not in CORRIDOR_SOLVERS):
        return (f"[nmpc] solver = {scenario.nmpc.solver!r} does not carry the plan's corridor "
                f"rows; allowed: {', '.join(map(repr, CORRIDOR_SOLVERS))}, or "
                "[nmpc] corridor = false")
    if scenario.nmpc.terminal_cost != "riccati":
        return None
    try:
        SlungLoadOcp.from_settings(
            PredictionModel.from_params(scenario.vehicle, scenario.believed_load,
                                        scenario.environment),
            scenario.weights, scenario.constraints, scenario.nmpc)
    except ValueError as error:
        return str(error)
    return None


def _geometric(scenario: Scenario) -> System:
    """Sreenath-Lee-Kumar geometric load-position control with flatness feed-forward, designed
    on the load the scenario believes in, bounded by its Table 1."""
    from slung_drake.physics.dynamics import PredictionModel
    from slung_drake.systems.geometric import GeometricController

    model = PredictionModel.from_params(scenario.vehicle, scenario.believed_load,
                                        scenario.environment)
    return GeometricController(model, scenario.constraints)


def _team_geometric(scenario: TeamScenario) -> System:
    """The cooperative geometric controller (Lee, TCST 2018; RotorTM) for a team, from its
    spread and tension bounds (:attr:`TeamScenario.gains`); a team of one with a point
    payload is flown by the single vehicle's geometric law (:func:`team_of_one`)."""
    import numpy as np

    from slung_drake.control.team import TeamModel
    from slung_drake.params import LoadParams
    from slung_drake.physics.dynamics import PredictionModel
    from slung_drake.systems.geometric import GeometricController
    from slung_drake.systems.team_geometric import TeamGeometricController
    from slung_drake.systems.team_of_one import team_of_one

    vehicle, payload, env = scenario.vehicle, scenario.payload, scenario.environment
    if scenario.num_vehicles == 1 and not payload.rigid:
        load = LoadParams(mass=payload.mass, cable_length=scenario.members[0].cable_length)
        return team_of_one(GeometricController(
            PredictionModel.from_params(vehicle, load, env), scenario.constraints))
    model = TeamModel((vehicle.mass,) * scenario.num_vehicles, tuple(scenario.cable_lengths),
                      payload.mass, scenario.attachments,
                      np.diag(payload.inertia) if payload.rigid else None, env.gravity)
    return TeamGeometricController(model, scenario.constraints, scenario.gains)


def _team_prediction_model(scenario: TeamScenario) -> tuple[TeamPredictionModel, float]:
    """The team prediction model of ``scenario`` and the spread [rad] its designs hover at:
    the file's, or the cable vertical for a team of one (one cable cannot hold the payload
    still off the vertical)."""
    from slung_drake.physics.team_model import TeamPredictionModel

    model = TeamPredictionModel.from_params(scenario.vehicle, scenario.payload,
                                            scenario.members, scenario.environment)
    return model, scenario.team.cable_angle if scenario.num_vehicles > 1 else 0.0


def _team_lqr(scenario: TeamScenario) -> System:
    """The paper's LQR for a team (:mod:`slung_drake.systems.team_lqr`): designed on the team
    prediction model at the hover of the reference's start (the cables at the file's spread,
    a rigid payload at the start's yaw) with the file's :class:`~slung_drake.params.team.
    TeamWeights`. A team of one is the team model with N = 1 (the single LQR's ports are the
    prediction state's and its output a direct feedthrough, which the detailed payload's
    witness functions do not allow), designed at its only hover, the cable vertical."""
    from slung_drake.systems.team_lqr import TeamLqrController

    model, spread = _team_prediction_model(scenario)
    return TeamLqrController(model, spread, scenario.weights,
                             initial_yaw=scenario.initial.payload_rpy[2])


def _team_nmpc(scenario: TeamScenario, solver: str | None = None) -> System:
    """The team NMPC (:mod:`slung_drake.systems.team_nmpc`): multiple shooting over the team
    prediction model with the file's ``[nmpc]`` settings (``solver`` overrides its solver),
    ``[weights]``, Table 1's vehicle bounds and ``[team]``'s tension, spacing and payload-tilt
    bounds; the hover of its cost at the file's spread (the cable vertical for a team of one)."""
    import numpy as np

    from slung_drake.control.nmpc.team_ocp import TeamOcpBounds
    from slung_drake.systems.nmpc import reserved_thrust_bound
    from slung_drake.systems.team_nmpc import TeamNmpcController

    model, spread = _team_prediction_model(scenario)
    settings = (scenario.nmpc if solver is None
                else dataclasses.replace(scenario.nmpc, solver=solver))
    bounds = TeamOcpBounds(tension_min=scenario.team.min_tension,
                           tension_max=scenario.max_tension,
                           min_distance=scenario.team.min_vehicle_distance,
                           payload_tilt_max=scenario.team.max_payload_tilt)
    # The plan keeps each vehicle's torque reserve, as one vehicle's NMPC does: the most
    # loaded vehicle's hover thrust sets the share the reserve may take.
    hover_thrust = float(np.min(model.hover((0.0, 0.0, 0.0), spread)[1][2::3]))
    constraints = dataclasses.replace(scenario.constraints, thrust_min=max(
        scenario.constraints.thrust_min,
        reserved_thrust_bound(scenario.vehicle, scenario.environment, settings, hover_thrust)))
    return TeamNmpcController(model, spread, settings, bounds, scenario.weights, constraints)


#: The built-in controllers, in their listing order.
BUILTIN: tuple[ControllerEntry, ...] = (
    ControllerEntry(
        "nmpc", _nmpc, "NMPC", "#1f77b4",
        "the paper's nonlinear MPC: multiple shooting over the prediction model, every "
        "Table 1 constraint (docs/nmpc.md)",
        options=("solver",), solve_times=True, failures=True, plans=True, disturbance=True,
        adaptive=True, corridor=True, design_problem=_nmpc_problem, team=_team_nmpc,
        paper={"load_displacement": {"ground_contact": False, "settling_s": 4.0},
               "wind_gust": {"ground_contact": False},
               "waypoint_square": {"rmsd_quad_m": 0.064, "rmsd_load_m": 0.091},
               "load_circle": {"rmsd_quad_m": 0.779, "rmsd_load_m": 0.915}}),
    ControllerEntry(
        "lqr", _lqr, "LQR", "#d62728",
        "the paper's LQR at hover (Drake's LinearQuadraticRegulator), deliberately "
        "unsaturated",
        disturbance=True, adaptive=True, design_problem=_lqr_problem, team=_team_lqr,
        paper={"load_displacement": {"ground_contact": True, "settling_s": 4.0},
               "wind_gust": {"ground_contact": False},
               "waypoint_square": {"rmsd_quad_m": 0.569, "rmsd_load_m": 0.021},
               "load_circle": {"rmsd_quad_m": 0.781, "rmsd_load_m": 0.924,
                               "ground_contact": True}},
        paper_era=("load_displacement",)),
    ControllerEntry(
        "geometric", _geometric, "geometric", "#2ca02c",
        "geometric load-position control with differential-flatness feed-forward "
        "(Sreenath, Lee, Kumar, CDC 2013; docs/controllers.md); teams: cooperative payload "
        "control (Lee, TCST 2018)", team=_team_geometric),
)


def palette_colour(name: str) -> str:
    """A fixed palette colour for ``name`` (the same in every process: a SHA-256, not hash())."""
    digest = hashlib.sha256(name.encode()).digest()
    return PALETTE[digest[0] % len(PALETTE)]


def _from_entry_point(point: importlib.metadata.EntryPoint) -> ControllerEntry:
    """The entry a plug-in's entry point registers (module docstring)."""
    dist = point.dist
    origin = "plug-in" if dist is None else f"plug-in {dist.name} {dist.version}"
    try:
        obj = point.load()
    except Exception as error:  # noqa: BLE001 - any import failure is the plug-in's
        raise RegistryError(f"controller plug-in {point.name!r} ({point.value}) cannot be "
                            f"loaded: {type(error).__name__}: {error}; allowed: an importable "
                            "factory or ControllerEntry") from None
    if isinstance(obj, ControllerEntry):
        if obj.name != point.name:
            raise RegistryError(f"controller plug-in {point.name!r}: its ControllerEntry is "
                                f"named {obj.name!r}; allowed: the entry point's own name")
        return dataclasses.replace(obj, origin=origin)
    if not callable(obj):
        raise RegistryError(f"controller plug-in {point.name!r} ({point.value}) is a "
                            f"{type(obj).__name__}; allowed: a factory(scenario, **options) or "
                            "a ControllerEntry")
    return _bare_entry(point.name, obj, origin)


def _bare_entry(name: str, factory: Factory, origin: str) -> ControllerEntry:
    """The entry of a bare factory: label its name, description its docstring's first line."""
    doc = (factory.__doc__ or "").strip()
    return ControllerEntry(name, factory, name, palette_colour(name),
                           doc.splitlines()[0] if doc else "(no description)", origin=origin)


def _name_problem(name: str, where: str, entries: Mapping[str, ControllerEntry]) -> str | None:
    """Why a new controller ``name`` (``where`` it comes from) cannot join ``entries``."""
    if name in entries or name in ALIASES:
        taken = "an alias" if name in ALIASES else (
            "a built-in controller" if entries[name].origin == "built-in"
            else f"a controller of {entries[name].origin}")
        return (f"controller {name!r} ({where}) collides with {taken}; allowed: a name not "
                f"in {', '.join([*entries, *ALIASES])}")
    if not _NAME.fullmatch(name):
        return f"controller name {name!r} ({where}) is not allowed; allowed: {_NAME_RULE}"
    return None


def _load() -> dict[str, ControllerEntry]:
    entries = {e.name: e for e in BUILTIN}
    for point in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        problem = _name_problem(point.name, f"plug-in {point.value}", entries)
        if problem is not None:
            raise RegistryError(problem)
        entries[point.name] = _from_entry_point(point)
    return entries


def register(name: str, factory: Factory | ControllerEntry) -> ControllerEntry:
    """Register a controller in this process (a notebook, a script), as an entry point would:
    ``factory`` a bare ``factory(scenario, **options)`` (label, colour and description from
    its name and docstring) or a full :class:`ControllerEntry` named ``name``. Refused with
    a :class:`RegistryError` (one line) as a plug-in's would be. Returns the entry."""
    entries = dict(registry())
    problem = _name_problem(name, "registered in this process", entries)
    if problem is not None:
        raise RegistryError(problem)
    if isinstance(factory, ControllerEntry):
        if factory.name != name:
            raise RegistryError(f"controller {name!r}: its ControllerEntry is named "
                                f"{factory.name!r}; allowed: the name it is registered under")
        found = dataclasses.replace(factory, origin="this process")
    else:
        found = _bare_entry(name, factory, "this process")
    global _REGISTRY
    _REGISTRY = {**entries, name: found}
    return found


_REGISTRY: dict[str, ControllerEntry] | None = None


def registry() -> Mapping[str, ControllerEntry]:
    """Every registered controller by name: the built-ins, then the plug-ins (read once)."""
    global _REGISTRY
    if _REGISTRY is None:
        _REGISTRY = _load()
    return _REGISTRY


def names() -> tuple[str, ...]:
    """The registered controller names, in listing order."""
    return tuple(registry())


def entry(name: str) -> ControllerEntry:
    """The entry of ``name``; a one-line ``ValueError`` naming the allowed names if unknown."""
    problem = unknown_problem(name)
    if problem is not None:
        raise ValueError(problem)
    return registry()[name]


def unknown_problem(name: Any) -> str | None:
    """Why ``name`` is not a registered controller, or None."""
    if isinstance(name, str) and name in registry():
        return None
    return (f"{name!r} is not a registered controller; allowed: "
            f"{', '.join(registry())} (`slung-drake controllers`)")


#: What each ``[estimator]`` switch needs: (the Scenario property, the entry's capability,
#: the input port it reads).
_NEEDS = (("offset_free", "disturbance", "disturbance"),
          ("adaptive", "adaptive", "load_parameters"))


def team_names() -> tuple[str, ...]:
    """The controllers that fly teams (the ``team`` capability), in listing order: what a
    team file without ``controllers`` flies."""
    return tuple(name for name, found in registry().items() if found.team is not None)


def unsupported_problem(name: str, scenario: Scenario | TeamScenario) -> str | None:
    """Why controller ``name`` cannot fly ``scenario`` (a team, without the ``team``
    capability; it lacks an input the scenario's ``[estimator]`` asks for), or None."""
    found = entry(name)
    if isinstance(scenario, TeamScenario):
        if found.team is not None:
            return None
        return (f"controller {name!r} cannot fly a team; allowed: "
                f"{', '.join(team_names()) or 'none registered'}")
    for switch, capability, port in _NEEDS:
        if getattr(scenario, switch) and not getattr(found, capability):
            capable = [e.name for e in registry().values() if getattr(e, capability)]
            return (f"controller {name!r} has no {port!r} input, which [estimator] {switch} "
                    f"= true needs; allowed: {', '.join(capable)}")
    return None


def options_for(name: str, **options: Any) -> dict[str, Any]:
    """The ``options`` (those not None) that controller ``name`` takes."""
    taken = entry(name).options
    return {key: value for key, value in options.items() if key in taken and value is not None}


def colour(name: str) -> str:
    """The plot colour of ``name`` (any case); a palette colour for an unregistered name."""
    found = registry().get(name.lower())
    return palette_colour(name.lower()) if found is None else found.colour
