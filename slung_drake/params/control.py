"""The controllers' side: state and input order, Table 1, Table 4, the low-level loop, the NMPC.

Units are SI; angles in rad, rates in rad/s, thrust in N (negative = upward, the inertial frame
has z down). Sources: constraints = Table 1 (docs/model.md#table-1-constraints); weights =
Table 4, exponents partly unreadable in the scan (docs/model.md#table-4-weights and
:class:`CostWeights`); the low-level loop's defaults come from ``docs/attitude_loop.md``; the
NMPC's from Table 2 (docs/model.md#table-2-nmpc-settings), and where they differ from it,
:class:`NmpcSettings` says why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from slung_drake.layouts import INPUT_NAMES, PREDICTION_STATE_NAMES
from slung_drake.params.base import (
    NEGATIVE,
    NON_NEGATIVE,
    POSITIVE,
    ParamSet,
    Range,
    choice_field,
    flag_field,
    integer_field,
    ranged,
)
from slung_drake.params.physical import EnvironmentParams, VehicleParams

__all__ = [
    "STATE_NAMES",
    "INPUT_NAMES",
    "ControlConstraints",
    "CostWeights",
    "MIXER_MODES",
    "LowLevelSettings",
    "SOLVERS",
    "INTEGRATORS",
    "QP_SOLVERS",
    "NmpcSettings",
]

#: Prediction-model state order, as :data:`slung_drake.layouts.PREDICTION_STATE_NAMES` (the
#: weights below are set by these names); INPUT_NAMES is the layouts module's too.
STATE_NAMES: tuple[str, ...] = PREDICTION_STATE_NAMES


def _default_thrust_bound(factor: float) -> float:
    return -factor * VehicleParams().mass * EnvironmentParams().gravity


@dataclass(frozen=True)
class ControlConstraints(ParamSet):
    """Table 1 of the paper. Angles in rad, rates in rad/s, thrust in N (negative = upward).

    The thrust defaults are -1.6 M g and -0.4 M g for the default vehicle; use
    :meth:`for_vehicle` to scale them for another mass or gravity. The sphere-surface
    constraints on r and s are ``|r| / sqrt(l^2 - s^2) <= swing_ratio_max`` (and for s);
    the paper's bound is 1 (load never at the equator).
    """

    roll_max: float = ranged(math.pi / 2, Range(0.0, math.pi / 2, lo_open=True),
                             "|phi| bound [rad]")
    pitch_max: float = ranged(math.pi / 2, Range(0.0, math.pi / 2, lo_open=True),
                              "|theta| bound [rad]")
    roll_rate_max: float = ranged(math.pi, POSITIVE, "|phi_dot| bound [rad/s]")
    pitch_rate_max: float = ranged(math.pi, POSITIVE, "|theta_dot| bound [rad/s]")
    thrust_min: float = ranged(_default_thrust_bound(1.6), NEGATIVE,
                               "most negative (strongest) collective thrust [N]")
    thrust_max: float = ranged(_default_thrust_bound(0.4), NEGATIVE,
                               "least negative (weakest) collective thrust [N]")
    swing_ratio_max: float = ranged(1.0, Range(0.0, 1.0, lo_open=True),
                                    "sphere-surface bound on r/sqrt(l^2-s^2), s/sqrt(l^2-r^2)")

    def _check_relations(self) -> None:
        if self.thrust_min >= self.thrust_max:
            self._fail("thrust_min", self.thrust_min,
                       f"less than thrust_max = {self.thrust_max:g} (both negative, z down)")

    @classmethod
    def for_vehicle(cls, vehicle: VehicleParams, env: EnvironmentParams,
                    low_factor: float = 0.4, high_factor: float = 1.6,
                    **overrides: float) -> ControlConstraints:
        """Table 1 with thrust bounds -high_factor M g .. -low_factor M g for this vehicle."""
        weight = vehicle.mass * env.gravity
        return cls(thrust_min=-high_factor * weight, thrust_max=-low_factor * weight, **overrides)


def _default_q() -> tuple[float, ...]:
    q = [1.0] * len(STATE_NAMES)
    q[STATE_NAMES.index("z")] = 1e3
    q[STATE_NAMES.index("r")] = 1e2
    q[STATE_NAMES.index("s")] = 1e2
    return tuple(q)


@dataclass(frozen=True)
class CostWeights(ParamSet):
    """Diagonal quadratic weights (Table 4), shared by the NMPC and the LQR.

    The paper gives identity everywhere except Q(z), Q(r), Q(s). Its scan shows Q(s) = 1e2
    clearly; the exponents of Q(z) and Q(r) are garbled. We read Q(z) = 1e3 and Q(r) = 1e2
    (= Q(s), symmetric swing weights). Q(r) = 1e3, the other reading, was measured to drive
    both controllers out of the flight envelope in scenario 1 on the detailed plant (the LQR's
    first pitch-rate demand is 26 rad/s; the load reaches the quad's horizontal plane), which
    contradicts the paper's results; with 1e2 the paper's scenario-1 findings reappear
    (README, "Results"). ``terminal_diag`` P defaults to Q, as in the paper; the NMPC uses it
    with ``NmpcSettings.terminal_cost = "weights"`` (its default is the Riccati cost-to-go).
    State order is :data:`STATE_NAMES`, input order :data:`INPUT_NAMES`.
    """

    state_diag: tuple[float, ...] = ranged(_default_q(), NON_NEGATIVE, "Q diagonal (12)")
    input_diag: tuple[float, float, float] = ranged((1.0, 1.0, 1.0), POSITIVE, "R diagonal (3)")
    terminal_diag: tuple[float, ...] = ranged(_default_q(), NON_NEGATIVE, "P diagonal (12)")

    _SIZES: ClassVar[dict[str, int]] = {
        "state_diag": len(STATE_NAMES), "input_diag": len(INPUT_NAMES),
        "terminal_diag": len(STATE_NAMES)}

    def _check_relations(self) -> None:
        for name, size in self._SIZES.items():
            if len(getattr(self, name)) != size:
                self._fail(name, getattr(self, name), f"exactly {size} numbers")

    @property
    def Q(self) -> np.ndarray:
        return np.diag(self.state_diag)

    @property
    def R(self) -> np.ndarray:
        return np.diag(self.input_diag)

    @property
    def P(self) -> np.ndarray:
        return np.diag(self.terminal_diag)


#: The mixer's desaturation strategies when a demand exceeds the motors
#: (explained in :mod:`slung_drake.control.allocation`).
MIXER_MODES: tuple[str, ...] = ("priority", "airmode", "clip")

#: A loop's natural frequency [rad/s]: from a loop a thousand times slower than the default
#: yaw loop (below that the D gain 2 zeta / w_n overflows: found by the validators' fuzzing).
_FREQUENCY = Range(1e-3, 1e4)
_DAMPING = Range(0.0, 100.0, lo_open=True)


@dataclass(frozen=True)
class LowLevelSettings(ParamSet):
    """The low-level loop below the top-level controllers: attitude law, saturation, mixer.

    Gains are given per axis as the natural frequency ``w_n`` [rad/s] and damping ratio
    ``zeta`` of the rigid-body loop ``J s^2 + P D s + P``, so they carry over to another
    airframe: ``P = J w_n^2`` [N m/rad], ``D = 2 zeta / w_n`` [s]. Defaults and why:
    ``docs/attitude_loop.md``. :meth:`paper` gives the paper-era loop.
    """

    mixer: str = choice_field("priority", MIXER_MODES,
                              "desaturation when the demand exceeds the motors")
    attitude_frequency: float = ranged(20.0, _FREQUENCY, "roll/pitch loop w_n [rad/s]")
    attitude_damping: float = ranged(0.8, _DAMPING, "roll/pitch loop damping ratio")
    yaw_frequency: float = ranged(2.0, _FREQUENCY, "yaw loop w_n [rad/s]")
    yaw_damping: float = ranged(1.0, _DAMPING, "yaw loop damping ratio")
    limit_torque: bool = flag_field(True, "output only the torque the mixer can give")
    anti_windup: bool = flag_field(True, "stop the desired angles running away")
    angle_error_max: float = ranged(0.1, Range(0.0, math.pi, lo_open=True),
                                    "anti-windup band on desired minus measured angle [rad]")
    windup_time: float = ranged(0.05, Range(1e-3, 10.0),
                                "time constant pulling a desired angle back into the band [s]")

    @classmethod
    def paper(cls, vehicle: VehicleParams | None = None) -> LowLevelSettings:
        """The paper-era loop: Corke's P = 100 N m/rad, D = 1 s (yaw 20, 2 s) for the X-4,
        per-rotor clipping, no torque limit, no anti-windup."""
        vehicle = vehicle or VehicleParams()
        jx, _, jz = vehicle.inertia
        return cls(mixer="clip",
                   attitude_frequency=math.sqrt(100.0 / jx),
                   attitude_damping=100.0 * 1.0 / (2.0 * math.sqrt(100.0 * jx)),
                   yaw_frequency=math.sqrt(20.0 / jz),
                   yaw_damping=20.0 * 2.0 / (2.0 * math.sqrt(20.0 * jz)),
                   limit_torque=False, anti_windup=False)

    def gains(self, inertia: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
        """``(P, D)`` per body axis (x, y, z) for principal inertias ``inertia`` [kg m^2]."""
        frequency = np.array([self.attitude_frequency, self.attitude_frequency,
                              self.yaw_frequency])
        damping = np.array([self.attitude_damping, self.attitude_damping, self.yaw_damping])
        return np.asarray(inertia, float) * frequency**2, 2.0 * damping / frequency


#: The NMPC's solvers, integrators and QP solvers (:class:`NmpcSettings`).
SOLVERS: tuple[str, ...] = ("ipopt", "snopt", "rti", "sqp")
INTEGRATORS: tuple[str, ...] = ("rk4", "gl")
QP_SOLVERS: tuple[str, ...] = ("dense", "osqp", "clarabel")
#: Terminal weights of the NMPC: the CostWeights' P, or the discrete Riccati cost-to-go at hover.
TERMINAL_COSTS: tuple[str, ...] = ("weights", "riccati")


@dataclass(frozen=True)
class NmpcSettings(ParamSet):
    """How the NMPC discretises and solves the paper's OCP (docs/model.md#table-2-nmpc-settings).

    Units: seconds for ``step``, ``control_period`` and ``time_budget``. Tolerances are in the
    OCP's own units (cost and constraint residuals in SI state units). Defaults and why:

    * ``step`` 0.1 s with ``horizon`` 30: a 3 s horizon covers ~1.4 pendulum periods
      (omega_p = 3.0 rad/s for the default vehicle and load). The paper's printed 0.4 s (a 12 s
      horizon) is not used: see benchmarks/README.md for what was measured.
    * ``integrator`` "rk4" with 1 substep: the paper used 4 Gauss-Legendre steps (ACADO); "gl"
      with ``substeps`` 4 reproduces that and is a setting away, but costs ~8x more per
      linearisation. One RK4 step of 0.1 s is within 1e-4 (measured 7e-5, SI state units) of a
      converged integration from random near-hover states.
    * ``solver`` "rti": one Gauss-Newton SQP iteration per control step, as the paper.
    * ``qp_solver`` "dense": the QP condensed onto the 3 N inputs, solved by a warm-started
      box active-set method (dense interior point when angle / sphere rows are needed); measured
      ~5x faster per RTI step than the sparse QP in Drake's Clarabel ("clarabel"), same iterates
      to ~1e-6. "osqp" is also available (it took up to ~160 ms on near-zero steps at the tight
      tolerances a converged SQP needs).
    * ``tolerance`` 1e-4: Ipopt/SNOPT optimality (scaled) and the SQP step; on scenario 1 it
      gives costs within ~3e-6 (relative) of the 1e-7 solutions. ``max_iterations`` 300 lets the
      linearly converging Gauss-Newton SQP (factor ~0.83-0.9 per iteration) reach it from a cold
      start in scenario 1 (measured 55 iterations with Q(r) = 1e3, 127 with Q(r) = 1e2).
    * ``nlp_cost_scale`` 1e-3: the scenario-1 cost is ~3e3; scaled to O(1) the quasi-Newton
      Ipopt in Drake needed 12 instead of 47 iterations per warm step (measured with
      Q(r) = 1e3) for a cost within ~1e-5 (relative) of the converged optimum.
    * ``nlp_chunk`` 10: intervals per Drake dynamics constraint (see
    :mod:`slung_drake.control.nmpc.nlp`).
    * ``terminal_cost`` "riccati": the last node is weighed with the discrete Riccati
      cost-to-go of the OCP's own one-interval map at hover, not the paper's P = Q, so the
      3 s horizon does not cut off the slow position modes (docs/nmpc.md#terminal-cost:
      scenario 1's quad RMSD 0.614 -> 0.533 m, the gust's 0.461 -> 0.429 m, scenarios 3-4
      unchanged within 1 mm). "weights" is the paper's.
    * ``control_period`` 0.02 s (50 Hz; the paper ran its RTI at ~200 Hz), ``time_budget`` 1 s
      (simulation use; set it to the control period for real-time use).
    """

    solver: str = choice_field("rti", SOLVERS,
                               "NLP method: Drake Ipopt/SNOPT, RTI, or converged SQP")
    horizon: int = integer_field(30, Range(1, 500), "shooting intervals N (Table 2: 30)")
    step: float = ranged(0.1, Range(1e-3, 2.0), "shooting interval length [s]")
    integrator: str = choice_field("rk4", INTEGRATORS, "rk4 (explicit) or gl (Gauss-Legendre)")
    substeps: int = integer_field(1, Range(1, 50), "integration steps per interval")
    gl_stages: int = integer_field(2, Range(1, 3), "Gauss-Legendre collocation points (order 2 s)")
    control_period: float = ranged(0.02, Range(1e-4, 10.0), "time between NMPC updates [s]")
    max_iterations: int = integer_field(300, Range(1, 10000), "NLP / SQP iteration limit per step")
    time_budget: float = ranged(1.0, POSITIVE, "wall-clock budget per control step [s]")
    tolerance: float = ranged(1e-4, Range(1e-14, 1.0), "optimality / SQP step tolerance")
    constraint_tolerance: float = ranged(1e-6, Range(1e-14, 1.0),
                                         "defect and bound violation tolerance")
    nlp_cost_scale: float = ranged(1e-3, Range(1e-9, 1e9, lo_open=True),
                                   "factor on the cost inside the ipopt / snopt NLP")
    nlp_chunk: int = integer_field(10, Range(1, 500),
                              "shooting intervals per dynamics constraint (ipopt / snopt)")
    levenberg_marquardt: float = ranged(
        1.0, Range(0.0, 1e6),
        "QP step regularisation mu: adds mu du' R du (0 = plain Gauss-Newton)")
    qp_solver: str = choice_field("dense", QP_SOLVERS, "QP solver for rti / sqp")
    rate_change_weight: float = ranged(
        10.0, Range(0.0, 1e6), "weight on changes of the commanded roll/pitch rates between "
        "inputs [1/(rad/s)^2]")
    usable_defect: float = ranged(
        1e-3, Range(1e-12, 1.0), "largest shooting defect [SI] of a limited solve still flown")
    torque_reserve: float = ranged(0.75, Range(0.0, 100.0),
                                   "roll/pitch torque kept free of the thrust bound [N m]")
    reserve_share: float = ranged(0.5, Range(0.0, 1.0),
                                  "most of the thrust margin above hover the reserve may take")
    corridor: bool = flag_field(
        True, "with a plan reference: keep the load and the quad inside the plan's free boxes "
        "(docs/planning.md#the-corridor; rti / sqp only)")
    terminal_cost: str = choice_field(
        "riccati", TERMINAL_COSTS,
        "terminal weight P: the Riccati cost-to-go at hover, or the weights' P (paper: P = Q)")

    def _check_relations(self) -> None:
        if not math.isfinite(self.time_budget):
            self._fail("time_budget", self.time_budget, f"a finite number in {POSITIVE}")
