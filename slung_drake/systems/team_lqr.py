"""``TeamLqrController``: the paper's LQR for a team, designed on the team prediction model.

The gain comes from Drake: :func:`design_team_lqr` linearises
:class:`~slung_drake.physics.team_model.TeamPredictionModel` at a hover (AutoDiffXd through
its generic ``derivatives``) and solves the continuous algebraic Riccati equation with
``LinearQuadraticRegulator(A, B, Q, R)``, the weights :class:`~slung_drake.params.team.
TeamWeights` (docs/controllers.md#team-lqr). The model's Baumgarte term moves the 2N
cable-gap directions, uncontrollable modes at the origin without it, to ``-w``
(docs/model.md#the-team-prediction-model). Where a mode is still out of every cable's reach
(a bar on two cables cannot be turned about their line) Drake's Riccati refuses, and the
design is made on the controllable part (:mod:`slung_drake.control.controllable`).

Frames, units and signs: the paper's inertial frame I (x forward, y right, **z down**),
gravity ``+g e3``, thrust ``T < 0`` lifting, SI units. The state is the model's
(:class:`~slung_drake.layouts.TeamPredictionLayout`): the payload's block (a point: position
and velocity in I; rigid: position, ZYX roll, pitch, yaw, velocity in I, angular velocity in
its body frame), then each vehicle's ``(x, y, z, vx, vy, vz, phi, theta)``.

Ports (N vehicles, i = 1..N), those of :class:`~slung_drake.systems.team_geometric.
TeamGeometricController`:

* input ``"payload_state"`` (12, :class:`~slung_drake.layouts.PayloadState`); a point
  payload's model block takes its position and velocity only;
* inputs ``"vehicle{i}_plant_state"`` (12, :class:`~slung_drake.layouts.PlantState`): its
  position, velocity, roll and pitch enter the model's state (yaw is the attitude loop's);
* input ``"flat_reference"`` (21): the payload's position and derivatives 1..5 row-major,
  then ``(psi_d, psi_d', psi_d'')`` (:func:`~slung_drake.control.reference.
  team_flat_reference`); only the position, velocity, yaw and yaw rate are read;
* outputs ``"vehicle{i}_u"`` (3): (phi_dot, theta_dot [rad/s], T [N]).

The law is ``u = u_hover - K (x - x_ref)`` with ``x_ref`` the hover
(:meth:`~slung_drake.physics.team_model.TeamPredictionModel.hover`, the cables at the
spread) moved to the reference's payload position, every body moving at the reference's
velocity, a rigid payload yawed to ``psi_d`` and turning at ``psi_d'``; the yaw error is
wrapped to (-pi, pi]. There is no saturation, on purpose, as for the single vehicle's LQR
(:mod:`slung_drake.systems.lqr`): the mixer clips what it asks for.

The hover is not yaw-invariant (the vehicles' roll and pitch are about I's axes), so a rigid
payload's gain is scheduled on the reference yaw: designed on a ``yaw_step`` grid, lazily,
each gain cached once designed. The commands are discrete state, updated every
``control_period`` seconds (first at t = 0) and held between updates, as the geometric team
block's: the detailed ``Payload`` block's witness functions abort on inputs that jump inside
an integration step, and a direct feedthrough of the vehicles' states would make every
integrator step a new command.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.autodiffutils import InitializeAutoDiff
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from slung_drake.control.controllable import stabilising_lqr
from slung_drake.control.reference import TEAM_FLAT_REFERENCE_SIZE
from slung_drake.control.team_reference import team_reference_state
from slung_drake.layouts import NUM_INPUTS, PayloadState, PlantState
from slung_drake.params.team import TeamWeights
from slung_drake.physics.team_model import TeamPredictionModel
from slung_drake.systems.team_geometric import declare_team_inputs, vehicle_port

__all__ = ["hover_jacobians", "design_team_lqr", "team_model_state", "TeamLqrLaw",
           "TeamLqrController"]

#: Where the flat reference keeps the yaw.
_YAW = TEAM_FLAT_REFERENCE_SIZE - 3


def hover_jacobians(model: TeamPredictionModel, x: np.ndarray, u: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B) = (df/dx, df/du)`` of the model at ``(x, u)``, exact (AutoDiffXd)."""
    ad = InitializeAutoDiff(np.concatenate([x, u]))[:, 0]
    f = model.derivatives(ad[:len(x)], ad[len(x):])
    J = np.vstack([v.derivatives() for v in f])
    return J[:, :len(x)], J[:, len(x):]


def design_team_lqr(model: TeamPredictionModel, hover_x: np.ndarray, hover_u: np.ndarray,
                    weights: TeamWeights) -> np.ndarray:
    """The LQR gain K (3N, n) on the model linearised at the hover ``(hover_x, hover_u)``."""
    A, B = hover_jacobians(model, np.asarray(hover_x, float), np.asarray(hover_u, float))
    Q, R = weights.Q(model.num_vehicles, model.rigid), weights.R(model.num_vehicles)
    try:  # a bar's roll about its attachments' line: designed on the controllable part
        K, _ = stabilising_lqr(A, B, Q, R, discrete=False)
    except ValueError as exc:
        raise ValueError("team LQR: the Riccati equation at this hover has no stabilising "
                         "solution; allowed: a model with a Baumgarte rate > 0") from exc
    return np.asarray(K)


def team_model_state(model: TeamPredictionModel, payload: np.ndarray,
                     vehicles: list[np.ndarray]) -> np.ndarray:
    """The model's state from the payload's state (12, :class:`~slung_drake.layouts.
    PayloadState`) and each vehicle's plant state (12, :class:`~slung_drake.layouts.
    PlantState`; yaw is the attitude loop's and is dropped)."""
    layout = model.layout
    x = np.empty(layout.size)
    x[layout.payload_position] = payload[PayloadState.POSITION]
    x[layout.payload_velocity] = payload[PayloadState.VELOCITY]
    if model.rigid:
        x[PayloadState.EULER] = payload[PayloadState.EULER]
        x[PayloadState.ANGULAR_VELOCITY] = payload[PayloadState.ANGULAR_VELOCITY]
    for i, vehicle in enumerate(vehicles):
        x[layout.vehicle(i)] = np.concatenate([
            vehicle[PlantState.POSITION], vehicle[PlantState.VELOCITY],
            vehicle[[PlantState.PHI, PlantState.THETA]]])
    return x


class TeamLqrLaw:
    """``u = u_hover - K (x - x_ref)`` (module docstring), its gain scheduled on the
    reference yaw for a rigid payload; plain numbers in, plain numbers out (the team NMPC's
    backup law as well as :class:`TeamLqrController`'s)."""

    def __init__(self, model: TeamPredictionModel, spread_angle: float,
                 weights: TeamWeights | None = None, yaw_step: float = math.radians(5.0),
                 initial_yaw: float = 0.0) -> None:
        self.model, self.spread_angle = model, spread_angle
        self.weights = TeamWeights() if weights is None else weights
        self.yaw_step = yaw_step
        self._gains: dict[int, np.ndarray] = {}
        self.gain(initial_yaw)  # designed now: a weight that cannot stabilise fails here

    def hover(self, yaw: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """The hover ``(x, u)`` with the payload at the origin, yawed ``yaw`` if rigid."""
        x, u, _ = self.model.hover((0.0, 0.0, 0.0), self.spread_angle,
                                   yaw if self.model.rigid else 0.0)
        return x, u

    def gain(self, yaw: float = 0.0) -> np.ndarray:
        """The gain designed at the grid yaw nearest ``yaw`` (a point payload's: one gain)."""
        key = round(yaw / self.yaw_step) if self.model.rigid else 0
        if key not in self._gains:
            x, u = self.hover(key * self.yaw_step)
            self._gains[key] = design_team_lqr(self.model, x, u, self.weights)
        return self._gains[key]

    def __call__(self, x: np.ndarray, flat: np.ndarray) -> np.ndarray:
        """``u`` (3N) at the model state ``x`` and the flat reference ``flat``."""
        yaw = float(flat[_YAW])
        hover_x, hover_u = self.hover(yaw)
        error = x - team_reference_state(hover_x, self.model, flat)
        if self.model.rigid:
            psi = PayloadState.PSI
            error[psi] = math.remainder(error[psi], 2.0 * math.pi)
        return hover_u - self.gain(yaw) @ error


class TeamLqrController(LeafSystem):
    """``u = u_hover - K (x - x_ref)`` for a team (module docstring). The ports as declared for
    N = 3 (``vehicle{i}_...`` for i = 1..N in general):

    .. pydrake_system::

        name: TeamLqrController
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
    """

    def __init__(self, model: TeamPredictionModel, spread_angle: float,
                 weights: TeamWeights | None = None, control_period: float = 0.01,
                 yaw_step: float = math.radians(5.0), initial_yaw: float = 0.0) -> None:
        super().__init__()
        self.model = model
        #: the law (its gains, designed lazily per yaw grid point)
        self.law = TeamLqrLaw(model, spread_angle, weights, yaw_step, initial_yaw)
        n = model.num_vehicles
        self._payload, self._vehicles, self._reference = declare_team_inputs(self, n)
        _, hover_u = self.law.hover(initial_yaw)
        self._u = [self.DeclareDiscreteState(hover_u[model.layout.input(i)]) for i in range(n)]
        self.DeclarePeriodicDiscreteUpdateEvent(control_period, 0.0, self._update)
        for i in range(n):
            self.DeclareStateOutputPort(vehicle_port(i + 1, "u"), self._u[i])

    def model_state(self, context: Context) -> np.ndarray:
        """The model's state from the input ports (module docstring)."""
        return team_model_state(self.model, self._payload.Eval(context),
                                [port.Eval(context) for port in self._vehicles])

    def command(self, context: Context) -> np.ndarray:
        """``u`` (3N) at the inputs of ``context``."""
        return self.law(self.model_state(context), self._reference.Eval(context))

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        u = self.command(context)
        for i, group in enumerate(self._u):
            discrete_state.set_value(group, u[i * NUM_INPUTS:(i + 1) * NUM_INPUTS])
