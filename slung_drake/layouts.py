"""The project's state and input layouts, and the one conversion between the two 12-states.

Two different 12-states travel through the diagram, and every index into either is written
here and nowhere else:

* the **prediction-model state** (:class:`PredictionState`), what the controllers plan with,
  measure and track (docs/model.md#state-and-input)::

      x, y, z, vx, vy, vz, phi, theta, r, s, r_dot, s_dot

  quad position and inertial velocity [m, m/s], roll and pitch [rad] (yaw is assumed 0), the
  load's horizontal offset from the quad's CoG along inertial x and y and its rate [m, m/s].
  The paper writes the velocity (u, v, w); the code calls it (vx, vy, vz), so ``u`` is only
  ever the input.
* the **detailed plant's state** (:class:`PlantState`), ``QuadrotorPlant``'s rigid body::

      x, y, z, phi, theta, psi, vx, vy, vz, omega_x, omega_y, omega_z

  position and inertial velocity [m, m/s], ZYX Euler angles [rad], body rates (p, q, r) in
  the body frame [rad/s]. The body rates are not called (p, q, r) because ``r`` is the
  load's offset in the prediction state.

A name that appears in both layouts means the same quantity (the quad's position, inertial
velocity, roll and pitch), which is how :func:`prediction_state` converts one into the other.
The controllers' view of the load is :class:`LoadState` ``(r, s, r_dot, s_dot)`` (the load
block's ``"load_state"`` output); the load block's own continuous state is :class:`CableState`
``(r, s, zeta, r_dot, s_dot, zeta_dot)``, the whole offset ``rho`` and its rate
(docs/slung_load.md#the-cable-as-it-is). The top-level command is :class:`Input`
``(phi_dot, theta_dot, T)``.

Frames and units: the paper's inertial frame I (x forward, y right, **z down**), SI units.

Ports say which layout they carry: a 12-state output or input is named ``"prediction_state"``
or ``"plant_state"`` (:attr:`PredictionState.PORT`, :attr:`PlantState.PORT`), and
:func:`require_same_layout` refuses a connection between the two, which Drake's ``Connect``
would accept (the sizes are equal).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

__all__ = [
    "PREDICTION_STATE_NAMES",
    "PLANT_STATE_NAMES",
    "LOAD_STATE_NAMES",
    "CABLE_STATE_NAMES",
    "INPUT_NAMES",
    "NUM_PREDICTION_STATES",
    "NUM_PLANT_STATES",
    "NUM_LOAD_STATES",
    "NUM_CABLE_STATES",
    "NUM_INPUTS",
    "PredictionState",
    "PlantState",
    "LoadState",
    "CableState",
    "PayloadState",
    "NUM_PAYLOAD_STATES",
    "PAYLOAD_STATE_NAMES",
    "Input",
    "TEAM_VEHICLE_STATE_NAMES",
    "POINT_PAYLOAD_STATE_NAMES",
    "TeamPredictionLayout",
    "LayoutMismatchError",
    "port_layout",
    "describe_layout",
    "require_same_layout",
    "prediction_state",
    "plant_and_load_states",
]

#: Prediction-model state order (docs/model.md#state-and-input); velocities in I (z down).
PREDICTION_STATE_NAMES: tuple[str, ...] = (
    "x", "y", "z", "vx", "vy", "vz", "phi", "theta", "r", "s", "r_dot", "s_dot")
#: ``QuadrotorPlant`` state order: position, Euler angles, inertial velocity, body rates.
PLANT_STATE_NAMES: tuple[str, ...] = (
    "x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "omega_x", "omega_y", "omega_z")
#: The controllers' view of the load (``SlungLoad``'s ``"load_state"``): offset from the quad's
#: CoG along inertial x, y, and its rate.
LOAD_STATE_NAMES: tuple[str, ...] = ("r", "s", "r_dot", "s_dot")
#: ``SlungLoad``'s continuous state: the whole offset ``rho = (r, s, zeta)`` in I and its rate
#: (the first two of each pair are :data:`LOAD_STATE_NAMES`' quantities).
CABLE_STATE_NAMES: tuple[str, ...] = ("r", "s", "zeta", "r_dot", "s_dot", "zeta_dot")
#: ``Payload``'s continuous state (the team's shared load, slung_drake/systems/payload.py):
#: position in I, ZYX roll, pitch, yaw, velocity in I, angular velocity in the payload's body
#: frame [m, rad, m/s, rad/s]; the same order as the plant's state.
PAYLOAD_STATE_NAMES: tuple[str, ...] = (
    "x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "omega_x", "omega_y", "omega_z")
#: Top-level command order: roll rate, pitch rate [rad/s], collective thrust [N] (< 0 lifts).
INPUT_NAMES: tuple[str, ...] = ("phi_dot", "theta_dot", "T")

NUM_PREDICTION_STATES = len(PREDICTION_STATE_NAMES)
NUM_PLANT_STATES = len(PLANT_STATE_NAMES)
NUM_LOAD_STATES = len(LOAD_STATE_NAMES)
NUM_CABLE_STATES = len(CABLE_STATE_NAMES)
NUM_INPUTS = len(INPUT_NAMES)
NUM_PAYLOAD_STATES = len(PAYLOAD_STATE_NAMES)


def _span(names: tuple[str, ...], first: str, last: str) -> slice:
    """The slice of ``names`` from ``first`` to ``last`` inclusive."""
    return slice(names.index(first), names.index(last) + 1)


def _at(names: tuple[str, ...], *which: str) -> tuple[int, ...]:
    """The indices of ``which`` in ``names``."""
    return tuple(names.index(name) for name in which)


class PredictionState:
    """Indices of the prediction-model state (module docstring); a namespace, not instantiated."""

    TITLE = "prediction-model layout"
    PORT = "prediction_state"  #: name of every port that carries this layout
    NAMES = PREDICTION_STATE_NAMES
    SIZE = NUM_PREDICTION_STATES
    X, Y, Z = _at(NAMES, "x", "y", "z")
    VX, VY, VZ = _at(NAMES, "vx", "vy", "vz")
    PHI, THETA = _at(NAMES, "phi", "theta")
    R, S, R_DOT, S_DOT = _at(NAMES, "r", "s", "r_dot", "s_dot")
    POSITION = _span(NAMES, "x", "z")            #: (x, y, z) in I [m]
    VELOCITY = _span(NAMES, "vx", "vz")          #: (vx, vy, vz) in I [m/s]
    ANGLES = _span(NAMES, "phi", "theta")        #: (phi, theta) [rad]
    LOAD_OFFSET = _span(NAMES, "r", "s")         #: (r, s) [m]
    LOAD_RATE = _span(NAMES, "r_dot", "s_dot")   #: (r_dot, s_dot) [m/s]


class PlantState:
    """Indices of ``QuadrotorPlant``'s state (module docstring); a namespace, not instantiated."""

    TITLE = "detailed-plant layout"
    PORT = "plant_state"  #: name of every port that carries this layout
    NAMES = PLANT_STATE_NAMES
    SIZE = NUM_PLANT_STATES
    X, Y, Z = _at(NAMES, "x", "y", "z")
    PHI, THETA, PSI = _at(NAMES, "phi", "theta", "psi")
    VX, VY, VZ = _at(NAMES, "vx", "vy", "vz")
    OMEGA_X, OMEGA_Y, OMEGA_Z = _at(NAMES, "omega_x", "omega_y", "omega_z")
    POSITION = _span(NAMES, "x", "z")                #: (x, y, z) in I [m]
    EULER = _span(NAMES, "phi", "psi")               #: (phi, theta, psi) [rad]
    VELOCITY = _span(NAMES, "vx", "vz")              #: (vx, vy, vz) in I [m/s]
    BODY_RATES = _span(NAMES, "omega_x", "omega_z")  #: (p, q, r) in the body frame [rad/s]


class LoadState:
    """Indices of the controllers' view of the load ``(r, s, r_dot, s_dot)``; a namespace."""

    NAMES = LOAD_STATE_NAMES
    SIZE = NUM_LOAD_STATES
    R, S, R_DOT, S_DOT = _at(NAMES, "r", "s", "r_dot", "s_dot")
    OFFSET = _span(NAMES, "r", "s")         #: (r, s) [m]
    RATE = _span(NAMES, "r_dot", "s_dot")   #: (r_dot, s_dot) [m/s]


class CableState:
    """Indices of ``SlungLoad``'s continuous state ``(r, s, zeta, r_dot, s_dot, zeta_dot)``."""

    NAMES = CABLE_STATE_NAMES
    SIZE = NUM_CABLE_STATES
    R, S, ZETA, R_DOT, S_DOT, ZETA_DOT = _at(NAMES, "r", "s", "zeta", "r_dot", "s_dot",
                                            "zeta_dot")
    RHO = _span(NAMES, "r", "zeta")              #: rho = (r, s, zeta) in I [m]
    RHO_DOT = _span(NAMES, "r_dot", "zeta_dot")  #: its rate in I [m/s]


class PayloadState:
    """Indices of ``Payload``'s state (docs/model.md#teams-several-vehicles-one-payload); a
    namespace, not instantiated.

    A point payload uses the same vector with the attitude and angular velocity held at 0.
    """

    TITLE = "payload layout"
    PORT = "payload_state"  #: name of the port that carries this layout
    NAMES = PAYLOAD_STATE_NAMES
    SIZE = NUM_PAYLOAD_STATES
    X, Y, Z = _at(NAMES, "x", "y", "z")
    PHI, THETA, PSI = _at(NAMES, "phi", "theta", "psi")
    VX, VY, VZ = _at(NAMES, "vx", "vy", "vz")
    OMEGA_X, OMEGA_Y, OMEGA_Z = _at(NAMES, "omega_x", "omega_y", "omega_z")
    POSITION = _span(NAMES, "x", "z")                #: (x, y, z) in I [m]
    EULER = _span(NAMES, "phi", "psi")               #: (phi, theta, psi) [rad]
    VELOCITY = _span(NAMES, "vx", "vz")              #: (vx, vy, vz) in I [m/s]
    ANGULAR_VELOCITY = _span(NAMES, "omega_x", "omega_z")  #: in the payload body frame [rad/s]


class Input:
    """Indices of the top-level command ``(phi_dot, theta_dot, T)``; a namespace."""

    NAMES = INPUT_NAMES
    SIZE = NUM_INPUTS
    PHI_DOT, THETA_DOT, THRUST = _at(NAMES, "phi_dot", "theta_dot", "T")
    RATES = _span(NAMES, "phi_dot", "theta_dot")  #: (phi_dot, theta_dot) [rad/s]


#: One vehicle's block of the team prediction model's state: the single prediction state's
#: first eight (position, inertial velocity, roll, pitch), without the load's offset.
TEAM_VEHICLE_STATE_NAMES: tuple[str, ...] = PREDICTION_STATE_NAMES[:PREDICTION_STATE_NAMES.index(
    "theta") + 1]
#: A point payload's block of the team prediction model's state: position and velocity in I.
POINT_PAYLOAD_STATE_NAMES: tuple[str, ...] = ("x", "y", "z", "vx", "vy", "vz")


@dataclass(frozen=True)
class TeamPredictionLayout:
    """The team prediction model's state and input (docs/model.md#the-team-prediction-model).

    State: the payload's block (a point: :data:`POINT_PAYLOAD_STATE_NAMES`; rigid: the
    ``Payload`` block's :data:`PAYLOAD_STATE_NAMES`), then one :data:`TEAM_VEHICLE_STATE_NAMES`
    block per vehicle; input: one :data:`INPUT_NAMES` block per vehicle. Vehicles are numbered
    from 0 here; the names say ``vehicle1`` for the first, as the logs do.
    """

    num_vehicles: int
    rigid: bool

    @property
    def payload_names(self) -> tuple[str, ...]:
        return PAYLOAD_STATE_NAMES if self.rigid else POINT_PAYLOAD_STATE_NAMES

    @property
    def payload(self) -> slice:
        """The payload's block."""
        return slice(0, len(self.payload_names))

    @property
    def payload_position(self) -> slice:
        return _span(self.payload_names, "x", "z")

    @property
    def payload_velocity(self) -> slice:
        return _span(self.payload_names, "vx", "vz")

    def vehicle(self, i: int) -> slice:
        """Vehicle ``i``'s block (0-based)."""
        start = len(self.payload_names) + i * len(TEAM_VEHICLE_STATE_NAMES)
        return slice(start, start + len(TEAM_VEHICLE_STATE_NAMES))

    def input(self, i: int) -> slice:
        """Vehicle ``i``'s ``(phi_dot, theta_dot, T)`` (0-based)."""
        return slice(i * NUM_INPUTS, (i + 1) * NUM_INPUTS)

    @property
    def size(self) -> int:
        return len(self.payload_names) + self.num_vehicles * len(TEAM_VEHICLE_STATE_NAMES)

    @property
    def num_inputs(self) -> int:
        return self.num_vehicles * NUM_INPUTS

    @property
    def names(self) -> tuple[str, ...]:
        """``payload.x``, ..., ``vehicle1.x``, ...: every state entry's name in order."""
        return tuple(f"payload.{n}" for n in self.payload_names) + tuple(
            f"vehicle{i + 1}.{n}" for i in range(self.num_vehicles)
            for n in TEAM_VEHICLE_STATE_NAMES)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(f"vehicle{i + 1}.{n}" for i in range(self.num_vehicles) for n in INPUT_NAMES)


_LAYOUTS = {layout.PORT: layout for layout in (PredictionState, PlantState, PayloadState)}


def port_layout(port_name: str
                ) -> type[PredictionState] | type[PlantState] | type[PayloadState] | None:
    """The 12-state layout a port of this name carries, or None if it carries neither: the
    layout's port name itself, or one vehicle's of a team, ``"vehicle<i>_<name>"``."""
    if port_name.startswith("vehicle"):
        index, _, rest = port_name[len("vehicle"):].partition("_")
        if index.isdigit():
            port_name = rest
    return _LAYOUTS.get(port_name)


def describe_layout(layout: type[PredictionState] | type[PlantState] | None) -> str:
    """The layout in words for messages, e.g. "the detailed-plant layout (x, y, z, phi, ...)"."""
    if layout is None:
        return "no 12-state layout"
    return f"the {layout.TITLE} ({', '.join(layout.NAMES)})"


class LayoutMismatchError(ValueError):
    """A port carrying one 12-state layout was wired to a port that expects another."""


class _Port(Protocol):
    """A Drake input or output port, as far as :func:`require_same_layout` uses it."""

    def get_name(self) -> str: ...

    def get_system(self) -> Any: ...


def require_same_layout(source: _Port, sink: _Port) -> None:
    """Refuse wiring the output port ``source`` into the input port ``sink`` unless both carry
    the same 12-state layout.

    Ports that carry neither layout pass. Raises :class:`LayoutMismatchError` naming both
    ports and both layouts, e.g. a plant's ``"plant_state"`` into a controller's
    ``"prediction_state"``.
    """
    carried, expected = port_layout(source.get_name()), port_layout(sink.get_name())
    if carried is not expected:
        raise LayoutMismatchError(
            f"cannot connect {source.get_system().get_name()}.{source.get_name()} to "
            f"{sink.get_system().get_name()}.{sink.get_name()}: the output carries "
            f"{describe_layout(carried)}, the input expects {describe_layout(expected)}")


# Where each prediction-state entry comes from: the plant's entry of the same name, or the
# load's (r, s, r_dot, s_dot).
_SHARED = [name for name in PREDICTION_STATE_NAMES if name in PLANT_STATE_NAMES]
_PLANT_TARGETS = np.array(_at(PREDICTION_STATE_NAMES, *_SHARED))
_PLANT_SOURCES = np.array(_at(PLANT_STATE_NAMES, *_SHARED))
_LOAD_TARGETS = np.array(_at(PREDICTION_STATE_NAMES, *LOAD_STATE_NAMES))


def prediction_state(plant_state: Sequence[float], load_state: Sequence[float]) -> np.ndarray:
    """The prediction-model state (12,) of a detailed plant state (12,) and load state (4,).

    Position, inertial velocity, roll and pitch come from the plant, (r, s, r_dot, s_dot) from
    the load; yaw and the body rates have no place in it and are dropped. Values are copied
    exactly.
    """
    plant, load = np.asarray(plant_state), np.asarray(load_state)
    if plant.shape != (NUM_PLANT_STATES,) or load.shape != (NUM_LOAD_STATES,):
        raise ValueError(f"expected a plant state ({NUM_PLANT_STATES},) and a load state "
                         f"({NUM_LOAD_STATES},); got {plant.shape} and {load.shape}")
    x = np.empty(NUM_PREDICTION_STATES, dtype=np.result_type(plant, load))
    x[_PLANT_TARGETS] = plant[_PLANT_SOURCES]
    x[_LOAD_TARGETS] = load
    return x


def plant_and_load_states(state: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """The detailed plant state (12,) and load state (4,) of a prediction-model state (12,).

    The inverse of :func:`prediction_state` where the prediction state says nothing: yaw 0
    and body rates 0 (the prediction model assumes yaw 0 and has no body rates).
    """
    x = np.asarray(state, dtype=float)
    if x.shape != (NUM_PREDICTION_STATES,):
        raise ValueError(f"expected a prediction state ({NUM_PREDICTION_STATES},), "
                         f"got {x.shape}")
    plant = np.zeros(NUM_PLANT_STATES)
    plant[_PLANT_SOURCES] = x[_PLANT_TARGETS]
    return plant, x[_LOAD_TARGETS].copy()
