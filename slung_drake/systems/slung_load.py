"""``SlungLoad``: the cable-suspended load as its own block (paper figure 3), taut or slack.

Its place in the paper's toolbox: docs/model.md#simulation-framework; the hybrid cable's
derivation: docs/slung_load.md#the-cable-as-it-is.

Frames, units and signs
-----------------------
Inertial frame I: x forward, y right, **z down**, SI units; gravity is ``+g e3``. The load is a
point mass m on a massless, inextensible cable of length l pivoting at the quad's centre of
gravity. Its offset from the quad is ``rho = (r, s, zeta)`` in I; ``zeta > 0`` below the quad's
horizontal plane. Taut, ``|rho| = l``; slack, ``|rho| < l``.

Ports
-----
Continuous state (6): :class:`slung_drake.layouts.CableState` ``(r, s, zeta, r_dot, s_dot,
zeta_dot)`` [m, m/s]. Discrete state: the cable's record (mode, slack and snap history; see
"Modes"). Set it with :meth:`SlungLoad.set_offset` or :meth:`SlungLoad.set_load_state`.

Inputs:

* ``"plant_state"`` (12): the ``QuadrotorPlant`` state, detailed-plant layout
  (:class:`slung_drake.layouts.PlantState`). Only the position and inertial velocity are used:
  the pivot is at the CoG, so attitude does not enter.
* ``"quad_force"`` (3): every force on the quad except the cable's, in I [N] (thrust + gravity +
  body drag; ``QuadrotorPlant``'s ``"non_cable_force"``).
* ``"wind"`` (3): the air's velocity in I [m/s]; reads as still air when not connected.

Outputs:

* ``"cable_force"`` (3): the cable's force **on the quad**, ``t rho / l`` [N] (``m g e3`` at
  hover; zero while slack). Connect it to the quad's ``"external_force"``.
* ``"cable_tension"`` (1): the tension t [N], never negative.
* ``"load_position"`` (3), ``"load_velocity"`` (3): the load's absolute position and velocity
  in I, ``p + rho`` and ``v + rho_dot`` [m, m/s].
* ``"load_state"`` (4): the controllers' view ``(r, s, r_dot, s_dot)``
  (:func:`slung_drake.physics.cable.controller_view`: exact while taut below the quad's plane).
* ``"load_modelled"`` (1): 1.0 while the view is exact (taut, below the quad's plane, inside
  :data:`slung_drake.physics.cable.VIEW_RADIUS` l), else 0.0: whether the controllers' prediction
  model can hold the load where it is.
* ``"cable_snap"`` (4): ``(g, dv)``: ``g = |rho| - l`` [m] while slack (-inf while taut), and
  the quad's velocity jump dv (3) [m/s] in I when the cable snaps taut at this instant (else 0).
  Connect it to the quad's ``"cable_snap"``: the quad applies its own share of the jerk.
* ``"slack"`` (1): 1.0 while the cable is slack, else 0.0.
* ``"slack_events"`` (1): taut-to-slack transitions so far (a context that starts slack counts
  one at its start time).
* ``"slack_time"`` (1): total time spent slack so far [s].
* ``"snaps"`` (1): slack-to-taut transitions (jerks) so far.

Dynamics
--------
Taut: the quad's and the load's accelerations are solved together, exactly, by
:func:`slung_drake.physics.dynamics.cable_coupling` with ``a_quad = quad_force / M`` and
``a_load = g e3 + D / m``; its tension is ``t*``. Slack: no cable force, the load is a free
point mass, ``rho_ddot = a_load - a_quad``. The load drag ``D = drag_force(v + rho_dot, wind,
Cd, A, rho_air)`` uses the load's absolute velocity relative to the wind; ``load_drag=False``
removes it (the prediction model's assumption). The quad integrates its own translational state
with ``cable_force`` as an external force; the two agree because both use the same tension.

Modes
-----
* ``CHART``: taut, on the lower-hemisphere chart ``(r, s)``: only (r, s, r_dot, s_dot) are
  integrated, ``zeta = +sqrt(l^2 - r^2 - s^2)`` follows from them (zeta slots held). This is
  the paper's parametrisation and the default mode of a hanging load.
* ``SPHERE``: taut, anywhere on the sphere (above the quad's plane too): all six states are
  integrated with the constrained acceleration and projected back onto ``|rho| = l`` at the
  start of every step (:func:`slung_drake.physics.cable.project_onto_sphere`).
* ``SLACK``: inside the sphere, all six states integrated freely.

Transitions, each an unrestricted update of this block's own state (``_resolved``): CHART ->
SPHERE when zeta falls below ``CHART_EXIT_DEPTH l``, SPHERE -> CHART above
``CHART_ENTRY_DEPTH l`` (same physics, another chart); taut -> SLACK when ``t*`` reaches 0
going down; SLACK -> taut when ``|rho|`` reaches l with the load moving outward: the snap
(:func:`slung_drake.physics.cable.snap`) removes the outward relative velocity (restitution
``LoadParams.restitution``), the block's rate jumps and the quad's velocity jump is published
on ``"cable_snap"`` for the quad's own update at the same instant (momentum conserved).
The tension's zero and the snap are located by Drake witness functions when the context has an
accuracy (``Context.SetAccuracy``; the isolation window is 0.01 accuracy seconds), and every
transition is checked again at the start of every step (what catches a tension made negative
by a jump of the controller's command, the charts' hand-over, which changes no physics, and
everything when no accuracy is set: then a transition is late by up to one step).

Why there is no algebraic loop
------------------------------
``cable_force`` has direct feedthrough from ``quad_force`` (the tension depends on how hard the
quad is being accelerated) and from ``plant_state`` and ``wind`` (load drag). The quad's
``non_cable_force`` depends on its state and rotor speeds but, by contract, **not** on its
``external_force`` or ``cable_snap`` inputs. So the loop ``quad.non_cable_force ->
load.quad_force -> load.cable_force -> quad.external_force`` contains one link without
feedthrough and Drake can evaluate it in order. ``load_position``, ``load_velocity`` and
``load_state`` have no feedthrough from ``quad_force`` or ``wind``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    ContinuousState,
    EventStatus,
    LeafSystem,
    State,
    UnrestrictedUpdateEvent,
    ValueProducer,
    WitnessFunctionDirection,
)

from slung_drake.layouts import (
    NUM_CABLE_STATES,
    NUM_LOAD_STATES,
    NUM_PLANT_STATES,
    CableState,
    PlantState,
)
from slung_drake.params import EnvironmentParams, LoadParams, VehicleParams
from slung_drake.physics.aero import STILL_AIR, drag_gain, gained_drag
from slung_drake.physics.cable import (
    CHART_ENTRY_DEPTH,
    CHART_EXIT_DEPTH,
    VIEW_RADIUS,
    controller_view,
    project_onto_sphere,
    snap,
)
from slung_drake.physics.dynamics import cable_coupling, load_offset

__all__ = ["SlungLoad", "CableMode"]


class CableMode:
    """The cable's modes (module docstring, "Modes"); the record's first entry."""

    CHART = 0   #: taut, on the lower-hemisphere chart (r, s)
    SPHERE = 1  #: taut, the whole offset integrated on the sphere
    SLACK = 2   #: inside the sphere, free


# Record (discrete state) layout.
_MODE = 0           # CableMode
_EVENTS = 1         # taut -> slack transitions so far
_SLACK_TIME = 2     # total duration of the finished slack intervals [s]
_SLACK_SINCE = 3    # start time of the current slack interval [s]
_LAST_TIME = 4      # time of the previous sample [s] (NaN before the first)
_LAST_TENSION = 5   # t* at the previous sample [N]
_SNAPS = 6          # slack -> taut transitions so far
_INITIAL_RECORD = np.array([CableMode.CHART, 0.0, 0.0, 0.0, math.nan, math.nan, 0.0])
_R, _S, _ZETA = int(CableState.R), int(CableState.S), int(CableState.ZETA)
_R_DOT, _S_DOT, _ZETA_DOT = (int(i) for i in (CableState.R_DOT, CableState.S_DOT,
                                               CableState.ZETA_DOT))
_VIEW = np.array([_R, _S, _R_DOT, _S_DOT])  # the chart's slots in the view's order
#: Where the chart is evaluated beyond its edge (inside an integration stage, before the step
#: check hands the load to the sphere): the depth is held at this fraction of l rather than NaN.
_CHART_FLOOR = 1e-3
#: A slack load on the sphere moving outward slower than this [m/s] grazes it (what is left of
#: a projection's rounding after a plastic snap); it does not snap again.
_GRAZING_SPEED = 1e-9
#: A load that goes slack on the sphere starts this fraction of l inside it (1.5 nm on a 1.5 m
#: cable), so that the snap witness ``|rho| - l`` starts negative: Drake triggers a witness
#: only from a strictly negative value, and one starting at 0 would miss a rebound that
#: returns within one step (measured: a bouncing load then gains energy at every step-late
#: snap, and never comes to rest).
_SLACK_INSET = 1e-9


@dataclass(frozen=True)
class _Coupling:
    """The cable's forces at one context (cached)."""

    constraint_tension: float  #: t* of the taut-cable solution [N] (0 while slack)
    tension: float             #: the tension applied, max(t*, 0), 0 while slack [N]
    cable_force: np.ndarray    #: force on the quad, tension * rho / l [N]
    rho_ddot: np.ndarray       #: load offset acceleration [m/s^2]


class _Cable:
    """The cable's state at one context (cached: read by every output and update; made at
    every state change, so kept cheap). On the chart the offset follows from (r, s) and is
    computed when first read: the derivatives never read it (the coupling kernel takes the
    chart's state), the outputs and the step's checks do."""

    __slots__ = ("x", "mode", "_length", "_rho", "_rho_dot")

    def __init__(self, x: np.ndarray, mode: int, cable_length: float) -> None:
        self.x = x            #: continuous state (6,)
        self.mode = mode      #: CableMode
        self._length = cable_length
        if mode == CableMode.CHART:
            self._rho = self._rho_dot = None
        else:
            self._rho, self._rho_dot = x[CableState.RHO], x[CableState.RHO_DOT]

    def _from_chart(self) -> None:
        # zeta from (r, s): plain floats, as load_offset does
        (r, s, _, r_dot, s_dot, _) = self.x.tolist()
        (rho, rho_dot) = load_offset(r, s, r_dot, s_dot, self._length)
        self._rho, self._rho_dot = np.array(rho), np.array(rho_dot)

    @property
    def rho(self) -> np.ndarray:
        """The offset in I (3,) [m]."""
        if self._rho is None:
            self._from_chart()
        return self._rho

    @property
    def rho_dot(self) -> np.ndarray:
        """Its rate (3,) [m/s]."""
        if self._rho_dot is None:
            self._from_chart()
        return self._rho_dot


@dataclass(frozen=True)
class _Resolution:
    """The cable's state after the transitions due at one context (cached)."""

    state: np.ndarray          #: continuous state (6,)
    record: np.ndarray         #: record
    changed: bool              #: whether state or record differ from the context's


@njit(cache=True, error_model="numpy")
def _offset(x, mode, l):
    """``rho`` and ``rho_dot`` (3,) of the cable state x (6,) in ``mode``: the chart's
    ``zeta = sqrt(l^2 - r^2 - s^2)``, ``zeta_dot = -(r r_dot + s s_dot) / zeta`` in CHART, the
    state's own slots otherwise."""
    rho = np.empty(3)
    rho_dot = np.empty(3)
    for i in range(3):
        rho[i] = x[i]
        rho_dot[i] = x[3 + i]
    if mode == 0:
        r, s = x[0], x[1]
        zeta = np.sqrt(max(l * l - r * r - s * s, (_CHART_FLOOR * l) ** 2))
        rho[2] = zeta
        rho_dot[2] = -(r * x[3] + s * x[4]) / zeta
    return rho, rho_dot


@njit(cache=True, error_model="numpy")
def _coupling(x, mode, quad_force, velocity, wind, gravity, drag, M, m, l):
    """The cable's forces in machine code (numba) for the cable state x (6,) in ``mode``, the
    quad's non-cable force (3,) [N], its velocity (3,) and the wind (3,) in I [m/s]:
    ``(t*, t, cable force on the quad (3,) [N], rho_ddot (3,) [m/s^2])`` (module docstring).
    Taut with ``t* <= 0`` (the step check makes it slack at the next step) the offset moves
    freely already; on the chart that keeps it on the sphere."""
    rho, rho_dot = _offset(x, mode, l)
    a_quad = quad_force / M
    relative = np.empty(3)  # wind minus the load's absolute velocity
    for i in range(3):
        relative[i] = wind[i] - (velocity[i] + rho_dot[i])
    a_load = gravity + gained_drag(drag, relative) / m
    _, coupled, constraint_tension = cable_coupling(rho, rho_dot, a_quad, a_load, M, m, l)
    if mode == 2:
        constraint_tension = 0.0
    taut = constraint_tension > 0.0
    tension = constraint_tension if taut else 0.0
    cable_force = np.empty(3)
    rho_ddot = np.empty(3)
    for i in range(3):
        cable_force[i] = tension * rho[i] / l
        rho_ddot[i] = coupled[i] if taut else a_load[i] - a_quad[i]
    return constraint_tension, tension, cable_force, rho_ddot


def _crossing_time(last_time: float, last_tension: float, time: float, tension: float) -> float:
    """Where the linear interpolant of t* between two samples crosses zero [s]."""
    if math.isnan(last_time) or (last_tension > 0.0) == (tension > 0.0):
        return time  # no earlier sample on the other side: the transition is now
    return last_time + (time - last_time) * last_tension / (last_tension - tension)


class SlungLoad(LeafSystem):
    """The slung load block (see the module docstring for ports, dynamics and modes).

    .. pydrake_system::

        name: SlungLoad
        input_ports:
        - plant_state
        - quad_force
        - wind
        output_ports:
        - cable_force
        - cable_tension
        - load_position
        - load_velocity
        - load_state
        - load_modelled
        - cable_snap
        - slack
        - slack_events
        - slack_time
        - snaps

    Inputs: the plant's state (``plant_state``), its non-cable force (3) [N] and the wind
    (3) [m/s], in I.
    Outputs: cable force on the quad (3) [N], tension [N], load position (3) [m] and velocity
    (3) [m/s] in I, the controllers' view ``(r, s, r_dot, s_dot)`` [m, m/s], the snap for the
    quad (4), and the cable's record (slack flag, slack count, slack time [s], snap count).
    """

    def __init__(self, vehicle: VehicleParams, load: LoadParams, env: EnvironmentParams,
                 load_drag: bool = True) -> None:
        super().__init__()
        for name, value, kind in (("vehicle", vehicle, VehicleParams), ("load", load, LoadParams),
                                  ("env", env, EnvironmentParams)):
            if not isinstance(value, kind):
                raise TypeError(f"SlungLoad: {name} must be a {kind.__name__}, "
                                f"got {type(value).__name__}")
        if not isinstance(load_drag, bool):
            raise TypeError(f"SlungLoad: load_drag must be True or False, got {load_drag!r}")
        self.vehicle = vehicle
        self.load = load
        self.env = env
        self.load_drag = load_drag
        self._gravity = np.array([0.0, 0.0, env.gravity])
        self._drag_gain = drag_gain(load.drag_coeff, load.drag_area, env.air_density)
        self._no_snap = np.array([-math.inf, 0.0, 0.0, 0.0])  # cable_snap while taut

        self.DeclareContinuousState(NUM_CABLE_STATES)
        self._record_index = self.DeclareDiscreteState(_INITIAL_RECORD)
        self._plant_state = self.DeclareVectorInputPort(PlantState.PORT, NUM_PLANT_STATES)
        self._quad_force = self.DeclareVectorInputPort("quad_force", 3)
        self._wind = self.DeclareVectorInputPort("wind", 3)

        inputs = {self._plant_state.ticket(), self._quad_force.ticket(), self._wind.ticket()}
        self._cable = self.DeclareCacheEntry(
            "cable state",
            ValueProducer(allocate=lambda: AbstractValue.Make(object()), calc=self._calc_cable),
            {self.xc_ticket(), self.xd_ticket()})
        self._coupling = self.DeclareCacheEntry(
            "cable coupling",
            ValueProducer(allocate=lambda: AbstractValue.Make(object()), calc=self._calc_coupling),
            {self._cable.ticket(), *inputs})
        self._snap_due = self.DeclareCacheEntry(
            "snap due",
            ValueProducer(allocate=lambda: AbstractValue.Make(object()),
                          calc=self._calc_snap_due),
            {self._cable.ticket()})
        self._resolution = self.DeclareCacheEntry(
            "cable transitions",
            ValueProducer(allocate=lambda: AbstractValue.Make(object()),
                          calc=self._calc_resolution),
            {self._coupling.ticket(), self._snap_due.ticket(), self._cable.ticket(),
             self.xd_ticket(), self.time_ticket(), *inputs})
        coupled = {self._coupling.ticket()}
        cable = {self._cable.ticket()}
        kinematic = {self._cable.ticket(), self._plant_state.ticket()}
        resolved = {self._resolution.ticket()}

        self.DeclareVectorOutputPort("cable_force", 3, self._calc_cable_force, coupled)
        self.DeclareVectorOutputPort("cable_tension", 1, self._calc_tension, coupled)
        self.DeclareVectorOutputPort("load_position", 3, self._calc_load_position, kinematic)
        self.DeclareVectorOutputPort("load_velocity", 3, self._calc_load_velocity, kinematic)
        self.DeclareVectorOutputPort("load_state", NUM_LOAD_STATES, self._calc_view, cable)
        self.DeclareVectorOutputPort("load_modelled", 1, self._calc_modelled, cable)
        self.DeclareVectorOutputPort("cable_snap", 4, self._calc_snap, {self._snap_due.ticket()})
        self.DeclareVectorOutputPort("slack", 1, self._calc_slack, resolved)
        self.DeclareVectorOutputPort("slack_events", 1, self._calc_slack_events, resolved)
        self.DeclareVectorOutputPort("slack_time", 1, self._calc_slack_time, resolved)
        self.DeclareVectorOutputPort("snaps", 1, self._calc_snaps, resolved)
        self.DeclarePerStepUnrestrictedUpdateEvent(self._apply_resolution)

        transition = UnrestrictedUpdateEvent(self._on_witness)
        self._witnesses = {
            "tension": self.MakeWitnessFunction(
                "cable tension reaches zero", WitnessFunctionDirection.kPositiveThenNonPositive,
                lambda context: self._coupled(context).constraint_tension, transition),
            "snap": self.MakeWitnessFunction(
                "slack cable reaches its length", WitnessFunctionDirection.kNegativeThenNonNegative,
                self._snap_guard, transition),
        }
        self._mode_witnesses = {
            CableMode.CHART: [self._witnesses["tension"]],
            CableMode.SPHERE: [self._witnesses["tension"]],
            CableMode.SLACK: [self._witnesses["snap"]],
        }

    # State --------------------------------------------------------------------------------
    def set_offset(self, context: Context, load_state: np.ndarray) -> None:
        """A taut load on the lower half of the sphere from the controllers' layout
        ``(r, s, r_dot, s_dot)`` [m, m/s], kept exactly as given; needs ``r^2 + s^2 < l^2``.
        The record restarts."""
        r, s, r_dot, s_dot = (float(v) for v in load_state)
        l = self.load.cable_length
        if not r * r + s * s < l * l:
            raise ValueError(f"SlungLoad: load offset (r, s) = ({r:g}, {s:g}) m is outside the "
                             f"cable's reach; allowed: r^2 + s^2 < l^2 = {l * l:g} m^2")
        rho, rho_dot = load_offset(r, s, r_dot, s_dot, l)
        self._restart(context, np.array([*rho, *rho_dot]),
                      CableMode.CHART if rho[2] > CHART_EXIT_DEPTH * l else CableMode.SPHERE)

    def set_load_state(self, context: Context, rho: np.ndarray, rho_dot: np.ndarray) -> None:
        """The load at offset ``rho`` from the quad's CoG with rate ``rho_dot``, in I [m, m/s].

        ``|rho| = l`` (to 1e-9 relative) is a taut cable, put exactly on the sphere with its
        radial rate removed: on the chart when deep enough below the quad, on the sphere
        otherwise. ``|rho| < l`` is a slack cable. The record restarts.
        """
        rho, rho_dot = np.asarray(rho, dtype=float), np.asarray(rho_dot, dtype=float)
        if rho.shape != (3,) or rho_dot.shape != (3,) or not (
                np.all(np.isfinite(rho)) and np.all(np.isfinite(rho_dot))):
            raise ValueError("SlungLoad: rho and rho_dot must be 3 finite numbers each [m, m/s]")
        l = self.load.cable_length
        distance = float(np.linalg.norm(rho))
        if distance > l * (1.0 + 1e-9) or distance == 0.0:
            raise ValueError(f"SlungLoad: |rho| = {distance:g} m is outside the cable's reach; "
                             f"allowed: 0 < |rho| <= l = {l:g} m")
        if distance >= l * (1.0 - 1e-9):
            rho, rho_dot = project_onto_sphere(rho, rho_dot, l)
            mode = CableMode.CHART if rho[2] > CHART_EXIT_DEPTH * l else CableMode.SPHERE
        else:
            mode = CableMode.SLACK
        self._restart(context, np.concatenate([rho, rho_dot]), mode)

    def _restart(self, context: Context, x: np.ndarray, mode: int) -> None:
        """The cable state x (6,) in ``mode`` with a new record (a slack start is an event)."""
        record = _INITIAL_RECORD.copy()
        record[_MODE] = mode
        if mode == CableMode.SLACK:
            record[_EVENTS] = 1.0
            record[_SLACK_SINCE] = context.get_time()
        context.SetContinuousState(x)
        context.SetDiscreteState(self._record_index, record)

    def mode(self, context: Context) -> int:
        """The cable's :class:`CableMode` in ``context`` (before any transition due there)."""
        return self._cable.Eval(context).mode

    def _calc_cable(self, context: Context, value: AbstractValue) -> None:
        x = context.get_continuous_state_vector().CopyToVector()
        mode = int(context.get_discrete_state(self._record_index).GetAtIndex(_MODE))
        value.set_value(_Cable(x, mode, self.load.cable_length))

    # Forces -------------------------------------------------------------------------------
    def _calc_coupling(self, context: Context, value: AbstractValue) -> None:
        cable = self._cable.Eval(context)
        wind = self._wind.Eval(context) if self._wind.HasValue(context) else STILL_AIR
        constraint_tension, tension, cable_force, rho_ddot = _coupling(
            cable.x, cable.mode, self._quad_force.Eval(context),
            self._plant_state.Eval(context)[PlantState.VELOCITY], wind, self._gravity,
            self._drag_gain if self.load_drag else 0.0, self.vehicle.mass, self.load.mass,
            self.load.cable_length)
        value.set_value(_Coupling(constraint_tension=constraint_tension, tension=tension,
                                  cable_force=cable_force, rho_ddot=rho_ddot))

    def _coupled(self, context: Context) -> _Coupling:
        return self._coupling.Eval(context)

    def DoCalcTimeDerivatives(self, context: Context, derivatives: ContinuousState) -> None:
        cable = self._cable.Eval(context)
        xdot = np.empty(NUM_CABLE_STATES)
        xdot[CableState.RHO] = cable.x[CableState.RHO_DOT]
        xdot[CableState.RHO_DOT] = self._coupled(context).rho_ddot
        if cable.mode == CableMode.CHART:  # zeta follows from (r, s): its slots are held
            xdot[_ZETA] = xdot[_ZETA_DOT] = 0.0
        derivatives.get_mutable_vector().SetFromVector(xdot)

    # Transitions --------------------------------------------------------------------------
    def _calc_snap_due(self, context: Context, value: AbstractValue) -> None:
        """The snap due at this context, or None: slack, on the sphere, moving outward. A
        function of the cable's own state (the quad reads it through ``cable_snap``)."""
        cable = self._cable.Eval(context)
        jerk = None
        if cable.mode == CableMode.SLACK:
            rho, rho_dot = cable.rho, cable.rho_dot
            distance = math.sqrt(float(rho @ rho))
            if distance >= self.load.cable_length and float(rho @ rho_dot) > (
                    _GRAZING_SPEED * distance):
                jerk = snap(rho, rho_dot, self.vehicle.mass, self.load.mass,
                            self.load.restitution)
        value.set_value(jerk)

    def _calc_resolution(self, context: Context, value: AbstractValue) -> None:
        """Every transition due at this context, applied (module docstring, "Modes")."""
        cable = self._cable.Eval(context)
        record = context.get_discrete_state(self._record_index).CopyToVector()
        l = self.load.cable_length
        tension = self._coupled(context).constraint_tension
        # With witness functions (a context accuracy) a crossing is isolated where it is, so
        # it is now; without, it is placed between this step's start and the last one's.
        witnessed = context.get_accuracy() is not None
        if (witnessed and cable.mode == CableMode.CHART and tension > 0.0
                and cable.rho[2] >= CHART_EXIT_DEPTH * l):
            # Taut, hanging on the chart: the common case, and nothing to do.
            value.set_value(_Resolution(state=cable.x, record=record, changed=False))
            return
        x, mode, rho, rho_dot = cable.x, cable.mode, cable.rho, cable.rho_dot
        time = context.get_time()
        old_mode = mode
        changed = not witnessed  # the record's last sample
        jerk = self._snap_due.Eval(context)
        if jerk is not None:
            rho, rho_dot = project_onto_sphere(rho, jerk.rho_dot, l)
            record[_SNAPS] += 1.0
            if jerk.restitution == 0.0:  # plastic: taut unless it would push
                tension = self._tension_at(context, np.concatenate([rho, rho_dot]),
                                           jerk.quad_velocity_change)
                if tension > 0.0:
                    mode = CableMode.SPHERE
                    record[_SLACK_TIME] += time - record[_SLACK_SINCE]
            else:  # the rebound moves it inward: still slack
                rho_dot = jerk.rho_dot
            x, changed = np.concatenate([rho, rho_dot]), True
        elif mode == CableMode.SLACK:
            pass
        elif tension <= 0.0:
            x, mode, changed = np.concatenate([rho, rho_dot]), CableMode.SLACK, True
            record[_EVENTS] += 1.0
            record[_SLACK_SINCE] = (time if witnessed else _crossing_time(
                record[_LAST_TIME], record[_LAST_TENSION], time, tension))
        elif mode == CableMode.CHART:
            if rho[2] < CHART_EXIT_DEPTH * l:
                x, mode, changed = np.concatenate([rho, rho_dot]), CableMode.SPHERE, True
        else:
            rho, rho_dot = project_onto_sphere(rho, rho_dot, l)
            x, changed = np.concatenate([rho, rho_dot]), True
            if rho[2] > CHART_ENTRY_DEPTH * l:
                mode = CableMode.CHART
        if mode == CableMode.SLACK and (old_mode != CableMode.SLACK or jerk is not None):
            inside = (1.0 - _SLACK_INSET) * l
            distance = math.sqrt(float(x[:3] @ x[:3]))
            if distance > inside:
                x = np.concatenate([x[:3] * (inside / distance), x[3:]])
        record[_MODE] = mode
        if not witnessed:
            record[_LAST_TIME] = time
            record[_LAST_TENSION] = tension
        value.set_value(_Resolution(state=x, record=record, changed=changed))

    def _tension_at(self, context: Context, x: np.ndarray, quad_velocity_change: np.ndarray
                    ) -> float:
        """t* of the taut cable at the cable state x (6,) [N], the quad's velocity changed by
        ``quad_velocity_change`` (3,) [m/s] and its non-cable force as it is."""
        wind = self._wind.Eval(context) if self._wind.HasValue(context) else STILL_AIR
        velocity = self._plant_state.Eval(context)[PlantState.VELOCITY] + quad_velocity_change
        return float(_coupling(
            x, CableMode.SPHERE, self._quad_force.Eval(context), velocity, wind, self._gravity,
            self._drag_gain if self.load_drag else 0.0, self.vehicle.mass, self.load.mass,
            self.load.cable_length)[0])

    def _resolved(self, context: Context) -> _Resolution:
        return self._resolution.Eval(context)

    def _apply_resolution(self, context: Context, state: State) -> EventStatus:
        resolved = self._resolved(context)
        if not resolved.changed:  # writing nothing keeps every cached value (measured: one
            return EventStatus.DidNothing()  # evaluation of the whole loop per step less)
        state.get_mutable_continuous_state().SetFromVector(resolved.state)
        state.get_mutable_discrete_state(self._record_index).SetFromVector(resolved.record)
        return EventStatus.Succeeded()

    def _on_witness(self, context: Context, event: UnrestrictedUpdateEvent, state: State
                    ) -> EventStatus:
        return self._apply_resolution(context, state)

    def DoGetWitnessFunctions(self, context: Context) -> list:
        """The witness functions of the current mode; none without a context accuracy (the
        step check then finds every transition, and an error-controlled ``Simulator`` would
        refuse to isolate witnesses)."""
        if context.get_accuracy() is None:
            return []
        return self._mode_witnesses[self.mode(context)]

    def _snap_guard(self, context: Context) -> float:
        """``|rho| - l`` [m] while slack, -l while taut (a witness: crosses 0 at the snap)."""
        cable = self._cable.Eval(context)
        if cable.mode != CableMode.SLACK:
            return -self.load.cable_length
        return math.sqrt(float(cable.rho @ cable.rho)) - self.load.cable_length

    # Outputs ------------------------------------------------------------------------------
    def _calc_cable_force(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._coupled(context).cable_force)

    def _calc_tension(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._coupled(context).tension)

    def _calc_load_position(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._plant_state.Eval(context)[PlantState.POSITION]
                             + self._cable.Eval(context).rho)

    def _calc_load_velocity(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._plant_state.Eval(context)[PlantState.VELOCITY]
                             + self._cable.Eval(context).rho_dot)

    def _calc_view(self, context: Context, output: BasicVector) -> None:
        cable = self._cable.Eval(context)
        if cable.mode == CableMode.CHART:  # the chart is the view
            output.SetFromVector(cable.x[_VIEW])
        else:
            output.SetFromVector(controller_view(cable.rho, cable.rho_dot,
                                                 self.load.cable_length))

    def _calc_modelled(self, context: Context, output: BasicVector) -> None:
        cable = self._cable.Eval(context)
        exact = cable.mode == CableMode.CHART or (
            cable.mode == CableMode.SPHERE and cable.rho[2] > 0.0
            and math.hypot(cable.rho[0], cable.rho[1]) <= VIEW_RADIUS * self.load.cable_length)
        output.SetAtIndex(0, 1.0 if exact else 0.0)

    def _calc_snap(self, context: Context, output: BasicVector) -> None:
        if self._cable.Eval(context).mode != CableMode.SLACK:  # read at every step: cheap
            output.SetFromVector(self._no_snap)
            return
        jerk = self._snap_due.Eval(context)
        output.SetFromVector(np.concatenate([
            [self._snap_guard(context)],
            np.zeros(3) if jerk is None else jerk.quad_velocity_change]))

    def _calc_slack(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, float(self._resolved(context).record[_MODE] == CableMode.SLACK))

    def _calc_slack_events(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._resolved(context).record[_EVENTS])

    def _calc_slack_time(self, context: Context, output: BasicVector) -> None:
        record = self._resolved(context).record
        ongoing = (context.get_time() - record[_SLACK_SINCE]
                   if record[_MODE] == CableMode.SLACK else 0.0)
        output.SetAtIndex(0, record[_SLACK_TIME] + ongoing)

    def _calc_snaps(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._resolved(context).record[_SNAPS])

