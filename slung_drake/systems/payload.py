"""``Payload``: one load carried by a team of N vehicles on N hybrid (slack/taut) cables.

The math lives in :mod:`slung_drake.physics.team`; the derivation in
docs/model.md#teams-several-vehicles-one-payload.
The single-vehicle block it generalises is :class:`slung_drake.systems.slung_load.SlungLoad`.

Frames, units and signs
-----------------------
Inertial frame I: x forward, y right, **z down**, SI units; gravity ``+g e3``. The payload's
body frame B (origin at its centre of mass, z down when level), ZYX roll-pitch-yaw
``R = Rz(psi) Ry(theta) Rx(phi)`` from B to I, as the quad's. Cable i joins vehicle i's CoG
``p_i`` to the attachment ``q_i = x + R a_i`` (``a_i`` in B); taut, its tension ``t_i >= 0``
pulls vehicle i by ``t_i n_i`` (``n_i`` from the vehicle towards the payload) and the payload
by ``-t_i n_i`` at ``q_i``. A ``"point"`` payload has every attachment at its centre and no
attitude (the angle and angular-velocity slots are held at 0).

Ports (i = 1 .. N)
------------------
Inputs:

* ``"vehicle{i}_plant_state"`` (12): vehicle i's ``QuadrotorPlant`` state
  (:class:`slung_drake.layouts.PlantState`); position and inertial velocity are used.
* ``"vehicle{i}_force"`` (3): every non-cable force on vehicle i in I [N]
  (``QuadrotorPlant``'s ``"non_cable_force"``; no feedthrough from its external force, so no
  algebraic loop).
* ``"wind"`` (3): air velocity in I [m/s] for the payload's drag; still air if unconnected.

Outputs:

* ``"payload_state"`` (12): :class:`slung_drake.layouts.PayloadState`.
* ``"cable{i}_force"`` (3): the force **on vehicle i**, ``t_i n_i`` [N] in I (connect to its
  ``"external_force"``); 0 while slack.
* ``"cable{i}_snap"`` (4): ``(G, dv_i)`` as ``SlungLoad``'s ``"cable_snap"`` (connect to
  vehicle i's ``"cable_snap"``): G [m] is the team's snap guard, the largest gap function of
  the slack cables (-inf while every cable is taut), and dv_i (3) [m/s] vehicle i's velocity
  jump of a snap due now (else 0). Every vehicle sees the same G, so a snap of any cable is
  isolated by every vehicle's witness at the same instant: an impulse through a taut cable
  moves its vehicle too.
* ``"cable_tensions"`` (N) [N]; ``"slack"`` (N): 1.0 where slack; ``"slack_events"`` (1):
  taut-to-slack transitions of all cables; ``"slack_time"`` (1): total time with at least
  one cable slack [s]; ``"snaps"`` (1): slack-to-taut transitions of all cables.

State
-----
Continuous (12): the payload, integrated exactly (Newton in I, Euler's equations in B with the
ZYX angle rates; gimbal lock raises :class:`~slung_drake.physics.envelope.GimbalLockError` like the
quad). Discrete: the record (per cable slack flag and snap-guard offset, counters).

Modes and transitions
---------------------
Taut cables pull with the LCP's tensions (:func:`slung_drake.physics.team.team_coupling`,
Baumgarte-stabilised, docs/model.md#stabilisation); slack cables pull nothing. A taut
cable goes slack when its tension in the LCP over the taut set is 0 (witness: its equality-
solve tension reaching 0 going down). Slack cables snap taut when their gap function reaches 0
with the ends separating (witness: G reaching 0 going up); every cable snapping at that
instant is resolved by one impulse LCP with restitution
(:func:`slung_drake.physics.team.snap_impulses`), the vehicles' shares published on
``cable{i}_snap``. Both are re-checked at the start of every step (an unrestricted update that
writes only when something changes); without a context accuracy no witnesses are declared and
a transition is late by up to one step.

A cable made slack (gone slack, grazing after a plastic snap, rebounding) gets a guard offset
so that its guard ``phi - offset`` starts ``SLACK_INSET l`` below 0: Drake triggers a witness
only from a strictly negative value (``SlungLoad`` moves its load inside instead; here the
payload's pose is shared by every cable, so the guard moves instead). The offset is 0 for a
cable well inside and at most ``MAX_GUARD_OFFSET l``.

The inputs are named ``vehicle{i}_plant_state``, not ``plant_state``, so
:func:`slung_drake.layouts.require_same_layout` does not recognise them as the plant layout.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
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

from slung_drake.layouts import NUM_PAYLOAD_STATES, NUM_PLANT_STATES, PayloadState, PlantState
from slung_drake.params import EnvironmentParams
from slung_drake.physics.aero import STILL_AIR, drag_gain, gained_drag
from slung_drake.physics.cable import REBOUND_SPEED_MIN
from slung_drake.physics.envelope import GimbalLockError
from slung_drake.physics.team import (
    BAUMGARTE_RATE,
    SNAP_GRAZING_SPEED,
    TeamSnap,
    _coupling,
    payload_derivative,
    snap_impulses,
)
from slung_drake.systems.quadrotor import GIMBAL_LOCK_COS

__all__ = ["Payload", "SLACK_INSET", "MAX_GUARD_OFFSET", "MAX_VEHICLES"]

#: A cable that goes slack starts with its snap guard this fraction of l below 0.
SLACK_INSET = 1e-9
#: ... but by at most this fraction of l: a snap found a step late (no witnesses) leaves the
#: cable beyond its length, and a rebound from there must not lengthen the cable it snaps on.
MAX_GUARD_OFFSET = 1e-6
#: The LCP's pivoting is exact and cheap up to here (2^N principal subsets at worst).
MAX_VEHICLES = 6
_KINDS = ("point", "rigid")
_POS, _VEL = PlantState.POSITION, PlantState.VELOCITY


@dataclass(frozen=True)
class _Team:
    """The cables' forces at one context (cached)."""

    tension: np.ndarray             #: (N,) [N]
    constraint_tension: np.ndarray  #: (N,) equality solve on the taut set [N]
    acceleration: np.ndarray        #: payload (3,) in I
    angular_acceleration: np.ndarray  #: (3,) in B
    direction: np.ndarray           #: (N, 3)
    gap: np.ndarray                 #: |d| - l (N,) [m]
    stretch: np.ndarray             #: (N,) [m/s]
    distance: np.ndarray            #: |d| (N,) [m]
    guard: float                    #: G, max over slack cables of gap - offset (-inf: none)


@dataclass(frozen=True)
class _SnapDue:
    snapping: np.ndarray  #: (N,) bool
    snap: TeamSnap


@dataclass(frozen=True)
class _Resolution:
    state: np.ndarray
    record: np.ndarray
    changed: bool


class Payload(LeafSystem):
    """The team's payload and its N cables (see the module docstring for ports and modes).

    The ports as declared for N = 1; with N vehicles ``vehicle{i}_plant_state`` and
    ``vehicle{i}_force`` repeat for i = 1 .. N before ``wind``, and ``cable{i}_force`` and
    ``cable{i}_snap`` after ``payload_state``.

    .. pydrake_system::

        name: Payload
        input_ports:
        - vehicle1_plant_state
        - vehicle1_force
        - wind
        output_ports:
        - payload_state
        - cable1_force
        - cable1_snap
        - cable_tensions
        - slack
        - slack_events
        - slack_time
        - snaps
    """

    def __init__(self, mass: float, cable_lengths: Sequence[float],
                 vehicle_masses: Sequence[float], *, kind: str = "point",
                 inertia: Sequence[float] = (1.0, 1.0, 1.0),
                 attachments: Sequence[Sequence[float]] | None = None,
                 restitution: float | Sequence[float] = 0.0, drag_coeff: float = 0.0,
                 drag_area: float = 0.0,
                 env: EnvironmentParams | None = None,
                 baumgarte_rate: float = BAUMGARTE_RATE) -> None:
        """
        Args:
            mass: m [kg] > 0.
            cable_lengths: l_i [m] > 0, one per vehicle (1 <= N <= MAX_VEHICLES).
            vehicle_masses: M_i [kg] > 0 (the vehicles' ``VehicleParams.mass``).
            kind: ``"point"`` or ``"rigid"``.
            inertia: principal moments (3,) about B's axes [kg m^2] (rigid only).
            attachments: a_i (N, 3) in B [m] (rigid; a point payload's are all 0).
            restitution: e in [0, 1] of every cable's snap, or one per cable.
            drag_coeff, drag_area: the payload's drag, ``aero.drag_force`` at its centre.
            env: gravity and air density (defaults if None).
            baumgarte_rate: w [rad/s] of the constraint stabilisation (0: none).
        """
        super().__init__()
        env = EnvironmentParams() if env is None else env
        lengths = np.array(cable_lengths, dtype=float).reshape(-1)
        n = lengths.size
        masses = np.array(vehicle_masses, dtype=float).reshape(-1)
        if not 1 <= n <= MAX_VEHICLES:
            raise ValueError(f"Payload: 1 to {MAX_VEHICLES} cables, got {n}")
        if masses.size != n or not (np.all(masses > 0) and np.all(lengths > 0)):
            raise ValueError("Payload: one positive vehicle mass and cable length per cable")
        if kind not in _KINDS:
            raise ValueError(f"Payload: kind must be one of {_KINDS}, got {kind!r}")
        restitution = np.broadcast_to(np.asarray(restitution, dtype=float), lengths.shape)
        if not (mass > 0 and np.all((0.0 <= restitution) & (restitution <= 1.0))
                and baumgarte_rate >= 0.0):
            raise ValueError("Payload: mass > 0, restitution in [0, 1], baumgarte_rate >= 0")
        rigid = kind == "rigid"
        points = (np.zeros((n, 3)) if attachments is None or not rigid
                  else np.array(attachments, dtype=float))
        inertia_array = np.array(inertia, dtype=float)
        if points.shape != (n, 3) or inertia_array.shape != (3,) or not np.all(
                inertia_array > 0):
            raise ValueError("Payload: attachments (N, 3) and three positive inertias")
        self.num_cables = n
        self.mass = float(mass)
        self.kind = kind
        self.rigid = rigid
        self.inertia = inertia_array
        self.attachments = points
        self.cable_lengths = lengths
        self.vehicle_masses = masses
        self.restitution = restitution.copy()  #: (N,) each cable's e
        self.env = env
        self.baumgarte_rate = float(baumgarte_rate)
        self._weight = np.array([0.0, 0.0, self.mass * env.gravity])
        self._drag_gain = drag_gain(drag_coeff, drag_area, env.air_density)
        # Record layout: slack flags (N), guard offsets (N), then the counters.
        self._slack = slice(0, n)
        self._offset = slice(n, 2 * n)
        self._events, self._slack_time, self._slack_since, self._snaps = (
            2 * n, 2 * n + 1, 2 * n + 2, 2 * n + 3)
        self._initial_record = np.zeros(2 * n + 4)

        state_index = self.DeclareContinuousState(NUM_PAYLOAD_STATES)
        self._record_index = self.DeclareDiscreteState(self._initial_record)
        self._plant_states = []
        self._forces = []
        for i in range(1, n + 1):
            self._plant_states.append(
                self.DeclareVectorInputPort(f"vehicle{i}_{PlantState.PORT}", NUM_PLANT_STATES))
            self._forces.append(self.DeclareVectorInputPort(f"vehicle{i}_force", 3))
        self._wind = self.DeclareVectorInputPort("wind", 3)

        every = {self.xc_ticket(), self.xd_ticket(), self.all_input_ports_ticket()}
        self._team = self._cache("team coupling", self._calc_team, every)
        self._snap_due = self._cache("snap due", self._calc_snap_due, every)
        self._resolution = self._cache("transitions", self._calc_resolution,
                                       every | {self.time_ticket()})
        team = {self._team.ticket()}
        resolved = {self._resolution.ticket()}
        self.DeclareStateOutputPort(PayloadState.PORT, state_index)
        for i in range(n):
            self.DeclareVectorOutputPort(
                f"cable{i + 1}_force", 3,
                lambda context, output, i=i: self._calc_cable_force(context, output, i), team)
            self.DeclareVectorOutputPort(
                f"cable{i + 1}_snap", 4,
                lambda context, output, i=i: self._calc_snap(context, output, i),
                {self._team.ticket(), self._snap_due.ticket()})
        self.DeclareVectorOutputPort("cable_tensions", n, self._calc_tensions, team)
        self.DeclareVectorOutputPort("slack", n, self._calc_slack_flags, resolved)
        self.DeclareVectorOutputPort("slack_events", 1, self._calc_slack_events, resolved)
        self.DeclareVectorOutputPort("slack_time", 1, self._calc_slack_time, resolved)
        self.DeclareVectorOutputPort("snaps", 1, self._calc_snaps, resolved)
        self.DeclarePerStepUnrestrictedUpdateEvent(self._apply_resolution)

        transition = UnrestrictedUpdateEvent(self._on_witness)
        self._tension_witnesses = [
            self.MakeWitnessFunction(
                f"cable {i + 1} tension reaches zero",
                WitnessFunctionDirection.kPositiveThenNonPositive,
                lambda context, i=i: float(self._team.Eval(context).constraint_tension[i]),
                transition)
            for i in range(n)]
        self._snap_witness = self.MakeWitnessFunction(
            "a slack cable reaches its length", WitnessFunctionDirection.kNegativeThenNonNegative,
            lambda context: self._team.Eval(context).guard, transition)

    def _cache(self, name: str, calc, tickets: set):
        return self.DeclareCacheEntry(
            name, ValueProducer(allocate=lambda: AbstractValue.Make(object()), calc=calc),
            tickets)

    # State --------------------------------------------------------------------------------
    def set_payload_state(self, context: Context, state: np.ndarray,
                          slack: Sequence[bool] | None = None) -> None:
        """The payload state (12,) (:class:`PayloadState`) and which cables are slack (all
        taut if None); the record restarts (each slack cable counts one slack event)."""
        x = np.array(state, dtype=float)
        if x.shape != (NUM_PAYLOAD_STATES,) or not np.all(np.isfinite(x)):
            raise ValueError(f"Payload: state must be {NUM_PAYLOAD_STATES} finite numbers")
        if not self.rigid:
            x[PayloadState.EULER] = 0.0
            x[PayloadState.ANGULAR_VELOCITY] = 0.0
        flags = np.zeros(self.num_cables) if slack is None else np.array(slack, dtype=float)
        if flags.shape != (self.num_cables,):
            raise ValueError(f"Payload: slack needs {self.num_cables} flags")
        record = self._initial_record.copy()
        record[self._slack] = flags > 0.5
        record[self._events] = float(np.sum(flags > 0.5))
        record[self._slack_since] = context.get_time()
        context.SetContinuousState(x)
        context.SetDiscreteState(self._record_index, record)

    def slack_flags(self, context: Context) -> np.ndarray:
        """(N,) bool: the cables slack in ``context`` (before any transition due there)."""
        return context.get_discrete_state(self._record_index).get_value()[self._slack] > 0.5

    # Physics ------------------------------------------------------------------------------
    def _vehicles(self, context: Context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, non-cable forces (N, 3) of the vehicles, in I."""
        states = np.array([port.Eval(context) for port in self._plant_states])
        forces = np.array([port.Eval(context) for port in self._forces])
        return states[:, _POS], states[:, _VEL], forces

    def _payload_force(self, context: Context, x: np.ndarray) -> np.ndarray:
        """Gravity + drag on the payload (3,) [N] in I."""
        if self._drag_gain == 0.0:
            return self._weight
        wind = self._wind.Eval(context) if self._wind.HasValue(context) else STILL_AIR
        return self._weight + gained_drag(self._drag_gain, wind - x[PayloadState.VELOCITY])

    def _solve(self, context: Context, x: np.ndarray, slack: np.ndarray,
               velocity_change: np.ndarray | None = None) -> tuple:
        position, velocity, force = self._vehicles(context)
        if velocity_change is not None:
            velocity = velocity + velocity_change
        return _coupling(x, self.rigid, self.mass, self.inertia, self.attachments,
                         self.cable_lengths, ~slack, position, velocity, force,
                         self.vehicle_masses, self._payload_force(context, x),
                         self.baumgarte_rate)

    def _calc_team(self, context: Context, value: AbstractValue) -> None:
        x = context.get_continuous_state_vector().CopyToVector()
        record = context.get_discrete_state(self._record_index).get_value()
        slack = record[self._slack] > 0.5
        (tension, constraint_tension, acceleration, angular, direction, gap, stretch,
         distance) = self._solve(context, x, slack)
        guard = (float(np.max((gap - record[self._offset])[slack])) if slack.any()
                 else -math.inf)
        value.set_value(_Team(tension=tension, constraint_tension=constraint_tension,
                              acceleration=acceleration, angular_acceleration=angular,
                              direction=direction, gap=gap, stretch=stretch, distance=distance,
                              guard=guard))

    def DoCalcTimeDerivatives(self, context: Context, derivatives: ContinuousState) -> None:
        x = context.get_continuous_state_vector().CopyToVector()
        if self.rigid:
            self._check_gimbal(x[PayloadState.THETA])
        team = self._team.Eval(context)
        derivatives.get_mutable_vector().SetFromVector(payload_derivative(
            x, self.rigid, team.acceleration, team.angular_acceleration))

    def _check_gimbal(self, theta: float) -> None:
        """Refuses the ZYX kinematics at gimbal lock, as ``QuadrotorPlant`` does."""
        cos_theta = math.cos(theta)
        if abs(cos_theta) < GIMBAL_LOCK_COS:
            raise GimbalLockError(
                f"Payload: pitch theta = {theta:.6f} rad is at the Euler-angle singularity "
                f"(|cos theta| = {abs(cos_theta):.2e} < {GIMBAL_LOCK_COS:g}); the ZYX "
                "kinematics are undefined at |theta| = pi/2", block=self.get_name())

    # Transitions --------------------------------------------------------------------------
    def _calc_snap_due(self, context: Context, value: AbstractValue) -> None:
        """The impulses of the cables snapping at this context, or None: slack, guard >= 0
        and separating (a function of the payload's and the vehicles' states)."""
        team = self._team.Eval(context)
        if team.guard < 0.0:
            value.set_value(None)
            return
        record = context.get_discrete_state(self._record_index).get_value()
        slack = record[self._slack] > 0.5
        snapping = slack & (team.gap - record[self._offset] >= 0.0) & (
            team.stretch > SNAP_GRAZING_SPEED * team.distance)
        if not snapping.any():
            value.set_value(None)
            return
        e = np.where(snapping & (self.restitution * team.stretch >= REBOUND_SPEED_MIN),
                     self.restitution, 0.0)
        x = context.get_continuous_state_vector().CopyToVector()
        position, velocity, _ = self._vehicles(context)
        jerk = snap_impulses(x, self.rigid, self.mass, self.inertia, self.attachments,
                             snapping | ~slack, e, position, velocity, self.vehicle_masses)
        value.set_value(_SnapDue(snapping=snapping, snap=jerk))

    def _calc_resolution(self, context: Context, value: AbstractValue) -> None:
        """Every transition due at this context, applied (module docstring)."""
        team = self._team.Eval(context)
        record = context.get_discrete_state(self._record_index).get_value().copy()
        x = context.get_continuous_state_vector().CopyToVector()
        slack = record[self._slack] > 0.5
        taut = ~slack
        due = self._snap_due.Eval(context)
        if due is None and not (taut & (team.constraint_tension <= 0.0)).any() and not (
                slack.any() and team.guard >= 0.0):
            value.set_value(_Resolution(state=x, record=record, changed=False))
            return
        was_slack = slack.any()
        lengths = self.cable_lengths
        tension, gap = team.tension, team.gap
        if due is not None:
            jerk = due.snap
            x[PayloadState.VELOCITY] += jerk.payload_dv
            if self.rigid:
                x[PayloadState.ANGULAR_VELOCITY] += jerk.payload_domega
            record[self._snaps] += float(np.sum(due.snapping))
            plastic = due.snapping & (jerk.restitution == 0.0)
            slack = slack & ~plastic
            tension = self._solve(context, x, slack, jerk.vehicle_dv)[0]
            grazing = plastic & (tension <= 0.0)  # plastic, but it would push: stays slack
            slack = slack | grazing
            tension = np.where(slack, 0.0, tension)
        going = ~slack & (tension <= 0.0)
        if going.any():
            slack = slack | going
            record[self._events] += float(np.sum(going))
        # Every slack cable's guard starts strictly below 0 again: the ones just made slack
        # (gone slack, grazing, rebounding) and any whose guard is not below -SLACK_INSET l
        # (at its length, not separating). Well inside, the offset is 0: the guard is the gap.
        guard = gap - record[self._offset]
        restart = going | (slack & (guard > -SLACK_INSET * lengths))
        if due is not None:
            restart |= due.snapping & slack
        record[self._offset] = np.where(
            restart, np.clip(gap + SLACK_INSET * lengths, 0.0, MAX_GUARD_OFFSET * lengths),
            record[self._offset])
        time = context.get_time()
        if was_slack and not slack.any():
            record[self._slack_time] += time - record[self._slack_since]
        elif slack.any() and not was_slack:
            record[self._slack_since] = time
        record[self._slack] = slack
        value.set_value(_Resolution(state=x, record=record, changed=True))

    def _apply_resolution(self, context: Context, state: State) -> EventStatus:
        resolved = self._resolution.Eval(context)
        if not resolved.changed:
            return EventStatus.DidNothing()
        state.get_mutable_continuous_state().SetFromVector(resolved.state)
        state.get_mutable_discrete_state(self._record_index).SetFromVector(resolved.record)
        return EventStatus.Succeeded()

    def _on_witness(self, context: Context, event: UnrestrictedUpdateEvent, state: State
                    ) -> EventStatus:
        return self._apply_resolution(context, state)

    def DoGetWitnessFunctions(self, context: Context) -> list:
        """The tension witnesses of the taut cables and the snap guard's while any is slack;
        none without a context accuracy (the step check then finds every transition)."""
        if context.get_accuracy() is None:
            return []
        slack = self.slack_flags(context)
        witnesses = [w for w, s in zip(self._tension_witnesses, slack, strict=True) if not s]
        if slack.any():
            witnesses.append(self._snap_witness)
        return witnesses

    # Outputs ------------------------------------------------------------------------------
    def _calc_cable_force(self, context: Context, output: BasicVector, i: int) -> None:
        team = self._team.Eval(context)
        output.SetFromVector(team.tension[i] * team.direction[i])

    def _calc_snap(self, context: Context, output: BasicVector, i: int) -> None:
        team = self._team.Eval(context)
        due = self._snap_due.Eval(context) if team.guard >= 0.0 else None
        jump = due.snap.vehicle_dv[i] if due is not None else (0.0, 0.0, 0.0)
        output.SetFromVector(np.array([team.guard, *jump]))

    def _calc_tensions(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._team.Eval(context).tension)

    def _calc_slack_flags(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._resolution.Eval(context).record[self._slack])

    def _calc_slack_events(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._resolution.Eval(context).record[self._events])

    def _calc_slack_time(self, context: Context, output: BasicVector) -> None:
        record = self._resolution.Eval(context).record
        ongoing = (context.get_time() - record[self._slack_since]
                   if (record[self._slack] > 0.5).any() else 0.0)
        output.SetAtIndex(0, record[self._slack_time] + ongoing)

    def _calc_snaps(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._resolution.Eval(context).record[self._snaps])
