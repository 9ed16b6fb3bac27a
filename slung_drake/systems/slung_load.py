"""``SlungLoad``: the cable-suspended load as its own block (paper figure 3).

Its place in the paper's toolbox: docs/model.md#simulation-framework.

Frames, units and signs
-----------------------
Inertial frame I: x forward, y right, **z down**, SI units; gravity is ``+g e3``. The load is a
point mass m on a massless, inextensible cable of length l pivoting at the quad's centre of
gravity. Its offset from the quad is ``rho = (r, s, zeta)`` in I with
``zeta = +sqrt(l^2 - r^2 - s^2)`` (load below the quad), as in :mod:`slung_drake.dynamics`.

Ports
-----
Continuous state (4): ``(r, s, r_dot, s_dot)`` [m, m/s] (:class:`slung_drake.layouts.LoadState`).
Discrete state: the slack record (see "Slack cable").

Inputs:

* ``"plant_state"`` (12): the ``QuadrotorPlant`` state, detailed-plant layout
  (:class:`slung_drake.layouts.PlantState`: position, Euler angles, inertial velocity, body
  rates). Only the position and inertial velocity are used: the pivot is at the CoG, so
  attitude does not enter.
* ``"quad_force"`` (3): every force on the quad except the cable's, in I [N] (thrust + gravity +
  body drag; ``QuadrotorPlant``'s ``"non_cable_force"``).
* ``"wind"`` (3): the air's velocity in I [m/s]; reads as still air when not connected (as
  in ``QuadrotorPlant``).

Outputs:

* ``"cable_force"`` (3): the cable's force **on the quad**, ``t rho / l`` [N] (it pulls the quad
  towards the load; ``m g e3`` at hover). Connect it to the quad's ``"external_force"``.
* ``"cable_tension"`` (1): the tension t [N], never negative (see "Slack cable").
* ``"load_position"`` (3), ``"load_velocity"`` (3): the load's absolute position and velocity
  in I, ``p + rho`` and ``v + rho_dot`` [m, m/s].
* ``"load_state"`` (4): ``(r, s, r_dot, s_dot)``.
* ``"slack"`` (1): 1.0 while the cable is slack, else 0.0.
* ``"slack_events"`` (1): how many times the cable went from taut to slack (a context that
  starts slack counts one event at its start time).
* ``"slack_time"`` (1): total time spent slack so far [s].

Dynamics
--------
The quad's and the load's accelerations are solved together, exactly, by
:func:`slung_drake.dynamics.cable_coupling` with ``a_quad = quad_force / M`` and
``a_load = g e3 + D / m``. The load drag ``D = drag_force(v + rho_dot, wind, Cd, A, rho_air)``
(:func:`slung_drake.aero.drag_force`, ``LoadParams.drag_coeff``/``drag_area``) uses the load's
absolute velocity relative to the wind; ``load_drag=False`` removes it, which makes this block
reproduce the prediction model's assumptions (no aerodynamics on the load). The block integrates
only ``(r, s)``; the quad integrates its own translational state with ``cable_force`` as an
external force, and the two agree because both use the same tension.

Why there is no algebraic loop
------------------------------
``cable_force`` has direct feedthrough from ``quad_force`` (the tension depends on how hard the
quad is being accelerated) and from ``plant_state`` and ``wind`` (load drag). The quad's
``non_cable_force`` depends on its state and rotor speeds but, by contract, **not** on its
``external_force`` input. So the loop ``quad.non_cable_force -> load.quad_force ->
load.cable_force -> quad.external_force`` contains one link without feedthrough and Drake can
evaluate it in order; the loop closes only through the quad's integrated state. (Were the
quad's force output to include the external force, Drake would reject the diagram at ``Build``
with an algebraic-loop error.) ``load_position``, ``load_velocity`` and ``load_state`` have no
feedthrough from ``quad_force`` or ``wind``.

Slack cable
-----------
The model needs tension > 0. The coupled solution's tension ``t*`` is evaluated everywhere;
when ``t* <= 0`` (e.g. the quad is pulled down faster than g) the cable is declared slack and
the block then uses **t = 0**: the cable never pushes, ``cable_force`` is zero, and the load's
offset accelerates as ``(r, s)_ddot = first two components of (a_load - a_quad)``. The
switch is continuous (t* = 0 at the boundary), so integration is not disturbed. Model limitation,
stated honestly: the ``(r, s)`` parametrisation still holds the load on the sphere
``|rho| = l`` while slack (``zeta`` follows from r, s), so the vertical relative motion of a
truly free-falling load and the jerk when the cable snaps taut are not modelled, and momentum
is not conserved while slack. Results during and after slack intervals are qualitative; the
outputs ``slack``, ``slack_events`` and ``slack_time`` make every such interval visible.

Slack events are recorded by a per-step discrete update that compares the sign of ``t*`` with
the recorded mode and places each crossing by linear interpolation of ``t*`` between the
previous step and this one, so the crossing time is localised within one integration step (to
second order for a smooth tension); a slack interval that begins and ends between two step
starts is not seen (limit the integrator's maximum step to resolve short ones). Outputs include
a pending transition at the current time, so they are always current. Drake witness functions
would localise the crossing exactly, but with Drake 1.51 they make an error-controlled
``Simulator`` (the default) throw unless the user calls ``Context.SetAccuracy``; a block that
crashes a default simulation is worse.

Load at the equator
-------------------
``r^2 + s^2 >= l^2`` (the load level with the quad or above) is outside the parametrisation
(``zeta`` is not real, ``zeta_dot`` divides by zero). Any evaluation in that state raises
:class:`~slung_drake.envelope.CableGeometryError` (a ``ModelEnvelopeError``, kind
``"load_at_quad_plane"``, ``block`` = this system's name) naming r, s, l and the allowed
region; the simulation stops there rather than continuing with invalid numbers.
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
    DiscreteValues,
    LeafSystem,
    ValueProducer,
)

from slung_drake.aero import STILL_AIR, drag_gain, gained_drag
from slung_drake.dynamics import cable_coupling, load_offset
from slung_drake.envelope import CableGeometryError
from slung_drake.layouts import NUM_LOAD_STATES, NUM_PLANT_STATES, LoadState, PlantState
from slung_drake.params import EnvironmentParams, LoadParams, VehicleParams

__all__ = ["SlungLoad", "CableGeometryError"]

# Slack record (discrete state) layout.
_SLACK = 0          # 1.0 while slack
_EVENTS = 1         # taut -> slack transitions so far
_SLACK_TIME = 2     # total duration of the finished slack intervals [s]
_SLACK_SINCE = 3    # start time of the current slack interval [s]
_LAST_TIME = 4      # time of the previous sample [s] (NaN before the first)
_LAST_TENSION = 5   # t* at the previous sample [N]
_INITIAL_RECORD = np.array([0.0, 0.0, 0.0, 0.0, math.nan, math.nan])


@dataclass(frozen=True)
class _Coupling:
    """The coupled solution at one context (cached)."""

    constraint_tension: float  #: t* of the taut-cable solution [N]; <= 0 means slack
    tension: float             #: max(t*, 0) [N]
    cable_force: np.ndarray    #: force on the quad, tension * rho / l [N]
    rho_ddot: np.ndarray       #: load offset acceleration [m/s^2]


def _crossing_time(last_time: float, last_tension: float, time: float, tension: float) -> float:
    """Where the linear interpolant of t* between two samples crosses zero [s]."""
    if math.isnan(last_time) or (last_tension > 0.0) == (tension > 0.0):
        return time  # no earlier sample on the other side: the transition is now
    return last_time + (time - last_time) * last_tension / (last_tension - tension)


def _advance_record(record: np.ndarray, time: float, tension: float) -> np.ndarray:
    """The slack record after the sample (time [s], t* [N])."""
    new = record.copy()
    slack = tension <= 0.0
    if slack != (record[_SLACK] > 0.5):
        crossing = _crossing_time(record[_LAST_TIME], record[_LAST_TENSION], time, tension)
        if slack:
            new[_SLACK] = 1.0
            new[_EVENTS] += 1.0
            new[_SLACK_SINCE] = crossing
        else:
            new[_SLACK] = 0.0
            new[_SLACK_TIME] += crossing - record[_SLACK_SINCE]
    new[_LAST_TIME] = time
    new[_LAST_TENSION] = tension
    return new


@njit(cache=True, error_model="numpy")
def _coupling(load_state, quad_force, velocity, wind, gravity, drag, M, m, l):
    """The coupled solution in machine code (numba) for the load state (4,), the quad's
    non-cable force (3,) [N], its velocity (3,) and the wind (3,) in I [m/s]:
    ``(t*, t, cable force on the quad (3,) [N], rho_ddot (3,) [m/s^2])`` (module docstring:
    :func:`slung_drake.dynamics.cable_coupling`, load drag of gain ``drag``, slack handling)."""
    rho, rho_dot = load_offset(load_state[0], load_state[1], load_state[2], load_state[3], l)
    a_quad = quad_force / M
    relative = np.empty(3)  # wind minus the load's absolute velocity
    for i in range(3):
        relative[i] = wind[i] - (velocity[i] + rho_dot[i])
    a_load = gravity + gained_drag(drag, relative) / m
    _, coupled, constraint_tension = cable_coupling(rho, rho_dot, a_quad, a_load, M, m, l)
    cable_force = np.empty(3)
    rho_ddot = np.empty(3)
    taut = constraint_tension > 0.0
    tension = constraint_tension if taut else 0.0
    for i in range(3):
        cable_force[i] = tension * rho[i] / l
        # slack: the cable carries nothing, the offset moves freely
        rho_ddot[i] = coupled[i] if taut else a_load[i] - a_quad[i]
    return constraint_tension, tension, cable_force, rho_ddot


class SlungLoad(LeafSystem):
    """The slung load block (see the module docstring for ports, dynamics and limits).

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
        - slack
        - slack_events
        - slack_time

    Inputs: the plant's state (``plant_state``), its non-cable force (3) [N] and the wind
    (3) [m/s], in I.
    Outputs: cable force on the quad (3) [N], tension [N], load position (3) [m] and velocity
    (3) [m/s] in I, ``(r, s, r_dot, s_dot)`` [m, m/s], and the slack record (flag, count, [s]).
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

        state_index = self.DeclareContinuousState(NUM_LOAD_STATES)
        self._record_index = self.DeclareDiscreteState(_INITIAL_RECORD)
        self._plant_state = self.DeclareVectorInputPort(PlantState.PORT, NUM_PLANT_STATES)
        self._quad_force = self.DeclareVectorInputPort("quad_force", 3)
        self._wind = self.DeclareVectorInputPort("wind", 3)

        self._coupling = self.DeclareCacheEntry(
            "cable coupling",
            ValueProducer(allocate=lambda: AbstractValue.Make(object()), calc=self._calc_coupling),
            {self.xc_ticket(), self._plant_state.ticket(), self._quad_force.ticket(),
             self._wind.ticket()})
        coupled = {self._coupling.ticket()}
        kinematic = {self.xc_ticket(), self._plant_state.ticket()}
        record = {self._coupling.ticket(), self.xd_ticket(), self.time_ticket()}

        self.DeclareVectorOutputPort("cable_force", 3, self._calc_cable_force, coupled)
        self.DeclareVectorOutputPort("cable_tension", 1, self._calc_tension, coupled)
        self.DeclareVectorOutputPort("load_position", 3, self._calc_load_position, kinematic)
        self.DeclareVectorOutputPort("load_velocity", 3, self._calc_load_velocity, kinematic)
        self.DeclareStateOutputPort("load_state", state_index)
        self.DeclareVectorOutputPort("slack", 1, self._calc_slack, record)
        self.DeclareVectorOutputPort("slack_events", 1, self._calc_slack_events, record)
        self.DeclareVectorOutputPort("slack_time", 1, self._calc_slack_time, record)
        self.DeclarePerStepDiscreteUpdateEvent(self._update_record)

    # Geometry -----------------------------------------------------------------------------
    def _check_geometry(self, context: Context, load_state: np.ndarray) -> None:
        """Raises :class:`CableGeometryError` outside ``r^2 + s^2 < l^2`` (module docstring)."""
        r, s = float(load_state[LoadState.R]), float(load_state[LoadState.S])
        l = self.load.cable_length
        if not r * r + s * s < l * l:
            raise CableGeometryError(
                f"SlungLoad: load offset (r, s) = ({r:.6g}, {s:.6g}) m at t = "
                f"{context.get_time():.6g} s gives r^2 + s^2 = {r * r + s * s:.6g} m^2 >= l^2 = "
                f"{l * l:.6g} m^2 (load at or above the quad's horizontal plane, where "
                f"zeta = sqrt(l^2 - r^2 - s^2) is not valid); allowed: r^2 + s^2 < l^2",
                block=self.get_name())

    def _offset(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """``rho`` and ``rho_dot`` in I [m, m/s]; raises outside ``r^2 + s^2 < l^2``."""
        load_state = context.get_continuous_state_vector().CopyToVector()
        self._check_geometry(context, load_state)
        r, s, r_dot, s_dot = load_state.tolist()
        rho, rho_dot = load_offset(r, s, r_dot, s_dot, self.load.cable_length)
        return np.array(rho), np.array(rho_dot)

    # Coupled solution ---------------------------------------------------------------------
    def _calc_coupling(self, context: Context, value: AbstractValue) -> None:
        load_state = context.get_continuous_state_vector().CopyToVector()
        self._check_geometry(context, load_state)
        wind = self._wind.Eval(context) if self._wind.HasValue(context) else STILL_AIR
        constraint_tension, tension, cable_force, rho_ddot = _coupling(
            load_state, self._quad_force.Eval(context),
            self._plant_state.Eval(context)[PlantState.VELOCITY], wind, self._gravity,
            self._drag_gain if self.load_drag else 0.0, self.vehicle.mass, self.load.mass,
            self.load.cable_length)
        value.set_value(_Coupling(constraint_tension=constraint_tension, tension=tension,
                                  cable_force=cable_force, rho_ddot=rho_ddot))

    def _coupled(self, context: Context) -> _Coupling:
        return self._coupling.Eval(context)

    def DoCalcTimeDerivatives(self, context: Context, derivatives: ContinuousState) -> None:
        state = context.get_continuous_state_vector().CopyToVector()
        xdot = np.empty(NUM_LOAD_STATES)
        xdot[LoadState.OFFSET] = state[LoadState.RATE]
        xdot[LoadState.RATE] = self._coupled(context).rho_ddot[:2]  # its x and y components
        derivatives.get_mutable_vector().SetFromVector(xdot)

    # Slack record -------------------------------------------------------------------------
    def _current_record(self, context: Context) -> np.ndarray:
        """The recorded slack history including a transition at the current time."""
        record = context.get_discrete_state(self._record_index).CopyToVector()
        return _advance_record(record, context.get_time(),
                               self._coupled(context).constraint_tension)

    def _update_record(self, context: Context, discrete_state: DiscreteValues) -> None:
        discrete_state.get_mutable_vector(self._record_index).SetFromVector(
            self._current_record(context))

    # Outputs ------------------------------------------------------------------------------
    def _calc_cable_force(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._coupled(context).cable_force)

    def _calc_tension(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._coupled(context).tension)

    def _calc_load_position(self, context: Context, output: BasicVector) -> None:
        rho, _ = self._offset(context)
        output.SetFromVector(self._plant_state.Eval(context)[PlantState.POSITION] + rho)

    def _calc_load_velocity(self, context: Context, output: BasicVector) -> None:
        _, rho_dot = self._offset(context)
        output.SetFromVector(self._plant_state.Eval(context)[PlantState.VELOCITY] + rho_dot)

    def _calc_slack(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._current_record(context)[_SLACK])

    def _calc_slack_events(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._current_record(context)[_EVENTS])

    def _calc_slack_time(self, context: Context, output: BasicVector) -> None:
        record = self._current_record(context)
        ongoing = context.get_time() - record[_SLACK_SINCE] if record[_SLACK] > 0.5 else 0.0
        output.SetAtIndex(0, record[_SLACK_TIME] + ongoing)
