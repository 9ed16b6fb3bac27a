"""``TeamGeometricController``: N vehicles carrying one payload, cooperative geometric control.

The math is :mod:`slung_drake.control.team` (T. Lee, IEEE TCST 2018; RotorTM's cooperative
controller); the derivation and the gains: docs/controllers.md#teams. Frames and units: inertial
z **down**, gravity ``+g e3``, thrust ``T < 0`` lifting, SI.

Ports (N vehicles, i = 1..N):

* input ``"payload_state"`` (12, :class:`~slung_drake.layouts.PayloadState`): position
  (I), roll, pitch, yaw (ZYX), velocity (I), angular velocity (payload body frame);
* inputs ``"vehicle{i}_plant_state"`` (12, :class:`~slung_drake.layouts.PlantState`);
* input ``"flat_reference"`` (21): the payload's flat output, position and derivatives
  1..5 row-major as :meth:`slung_drake.control.reference.Reference.flat_output` gives them, then
  the yaw reference ``(psi_d, psi_d', psi_d'')`` (:func:`~slung_drake.control.team.
  team_flat_reference`; a point payload ignores the yaw);
* outputs ``"vehicle{i}_u"`` (3): (phi_dot, theta_dot [rad/s], T [N]);
  ``"tension_setpoints"`` (N): the distributed tensions ``|f_i|`` [N]; ``"failures"``
  (1): how many updates the tension QP failed (and the fallback flew); ``"solve_time"``
  (1): the wall-clock time of the last update (wrench, tension QP and every vehicle's
  command) [s], the single NMPC's diagnostics' names (logged and reported as its).

Every ``gains.control_period`` seconds (first at t = 0) it runs the payload wrench, the
tension QP and each vehicle's force tracking, and holds the results between updates.
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, InputPort, LeafSystem

from slung_drake.control.reference import TEAM_FLAT_REFERENCE_SIZE, team_flat_reference
from slung_drake.control.team import (
    PayloadDemand,
    TeamGains,
    TeamModel,
    distribute_tensions,
    payload_wrench,
    vehicle_command,
    vehicle_force,
)
from slung_drake.layouts import NUM_INPUTS, NUM_PLANT_STATES, Input, PayloadState, PlantState
from slung_drake.params import ControlConstraints

__all__ = ["TeamGeometricController", "declare_team_inputs", "vehicle_port"]


def vehicle_port(index: int, what: str) -> str:
    """The name of vehicle ``index``'s (1-based) port: ``"vehicle{index}_{what}"``."""
    return f"vehicle{index}_{what}"


def declare_team_inputs(system: LeafSystem, count: int
                        ) -> tuple[InputPort, list[InputPort], InputPort]:
    """A team controller's inputs, as the team wiring feeds them
    (:mod:`slung_drake.simulation.team_wiring`): ``"payload_state"`` (12), then
    ``"vehicle{i}_plant_state"`` (12 each, i = 1..count), then ``"flat_reference"``
    (:data:`~slung_drake.control.reference.TEAM_FLAT_REFERENCE_SIZE`)."""
    payload = system.DeclareVectorInputPort(PayloadState.PORT, PayloadState.SIZE)
    vehicles = [system.DeclareVectorInputPort(vehicle_port(i + 1, PlantState.PORT),
                                              NUM_PLANT_STATES) for i in range(count)]
    reference = system.DeclareVectorInputPort("flat_reference", TEAM_FLAT_REFERENCE_SIZE)
    return payload, vehicles, reference


class TeamGeometricController(LeafSystem):
    """Cooperative geometric control of a payload on N cables (module docstring). The ports
    as declared for N = 3 (``vehicle{i}_...`` for i = 1..N in general):

    .. pydrake_system::

        name: TeamGeometricController
        input_ports:
        - payload_state
        - vehicle1_plant_state
        - vehicle2_plant_state
        - vehicle3_plant_state
        - flat_reference
        output_ports:
        - vehicle1_u
        - vehicle2_u
        - vehicle3_u
        - tension_setpoints
        - failures
        - solve_time
    """

    def __init__(self, model: TeamModel, constraints: ControlConstraints,
                 gains: TeamGains | None = None) -> None:
        super().__init__()
        gains = TeamGains() if gains is None else gains
        self.model, self.constraints, self.gains = model, constraints, gains
        n = model.count
        self._payload, self._vehicles, self._reference = declare_team_inputs(self, n)
        hover_u, hover_t = self._nominal_hover()
        self._u = [self.DeclareDiscreteState(hover_u[i]) for i in range(n)]
        self._tensions = self.DeclareDiscreteState(hover_t)
        self._failures = self.DeclareDiscreteState(np.zeros(1))
        self._solve_time = self.DeclareDiscreteState(np.zeros(1))
        # each vehicle's desired (phi, theta) at the last update, NaN before the first
        self._angles = self.DeclareDiscreteState(np.full(2 * n, np.nan))
        self.DeclarePeriodicDiscreteUpdateEvent(gains.control_period, 0.0, self._update)
        for i in range(n):
            self.DeclareStateOutputPort(vehicle_port(i + 1, "u"), self._u[i])
        self.DeclareStateOutputPort("tension_setpoints", self._tensions)
        self.DeclareStateOutputPort("failures", self._failures)
        self.DeclareStateOutputPort("solve_time", self._solve_time)

    def _nominal_hover(self) -> tuple[np.ndarray, np.ndarray]:
        """The commands and tensions before the first update: the payload hovering at rest,
        each vehicle holding its share, no rates."""
        model, gains = self.model, self.gains
        demand = payload_wrench(model, gains, np.zeros(PayloadState.SIZE),
                                team_flat_reference(np.zeros((6, 3))))
        dist = distribute_tensions(model, gains, demand)
        u = np.zeros((model.count, NUM_INPUTS))
        for i, f in enumerate(dist.forces):
            force = f - model.vehicle_masses[i] * model.gravity * np.array([0.0, 0.0, 1.0])
            u[i, Input.THRUST] = max(self.constraints.thrust_min,
                                     min(self.constraints.thrust_max, -np.linalg.norm(force)))
        return u, dist.tensions

    def demand(self, context: Context) -> PayloadDemand:
        """The payload wrench at the inputs of ``context`` (for inspection and tests)."""
        return payload_wrench(self.model, self.gains, self._payload.Eval(context),
                              self._reference.Eval(context))

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        start = time.perf_counter()
        model, gains = self.model, self.gains
        payload = self._payload.Eval(context)
        demand = payload_wrench(model, gains, payload, self._reference.Eval(context))
        yaw = float(payload[PayloadState.EULER][2]) if model.rigid else 0.0
        dist = distribute_tensions(model, gains, demand, yaw)
        last = context.get_discrete_state(self._angles).value().reshape(-1, 2)
        angles = np.empty_like(last)
        for i in range(model.count):
            vehicle = self._vehicles[i].Eval(context)
            force, _ = vehicle_force(model, gains, i, payload, vehicle, dist.forces[i],
                                     demand)
            u, angles[i] = vehicle_command(gains, self.constraints, vehicle, force, last[i])
            discrete_state.set_value(self._u[i], u)
        discrete_state.set_value(self._tensions, dist.tensions)
        failures = context.get_discrete_state(self._failures).value()[0]
        discrete_state.set_value(self._failures, [failures + float(dist.failed)])
        discrete_state.set_value(self._angles, angles.reshape(-1))
        discrete_state.set_value(self._solve_time, [time.perf_counter() - start])
