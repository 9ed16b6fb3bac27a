"""Loop analysis of the low-level attitude loop against the top-level loop it serves.

The top-level controllers are designed on a model whose inputs are the Euler rates
``(phi_dot, theta_dot)``: it assumes the attitude follows the commanded rates at once. The
attitude loop (:class:`slung_drake.systems.attitude.AttitudeController`) makes that true only
up to its bandwidth. This module measures how much of the top-level loop survives it, on the
linearised models at hover (small angles, no saturation, no flapping):

* the **ideal** loop: the prediction model linearised at hover with the LQR ``u = -K dx``
  (eigenvalues of ``A - B K``);
* the **cascaded** loop: the same, but each of roll and pitch goes through the attitude loop
  ``J phi_ddot = P (phi_d - phi) + P D (phi_dot_c - phi_dot)``, ``phi_d_dot = phi_dot_c``
  (two more states per axis: the body rate and the integrated desired angle).

Frames and units: the prediction model's (inertial z down, SI; rates rad/s, torques N m).
The LQR stands in for the NMPC too: near hover, with no constraint active, the NMPC's plan is
a finite-horizon LQR on the same model and weights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.primitives import Linearize

from slung_drake.layouts import Input, PredictionState
from slung_drake.params import (
    CostWeights,
    EnvironmentParams,
    LoadParams,
    LowLevelSettings,
    VehicleParams,
)
from slung_drake.systems.attitude import AttitudeController
from slung_drake.systems.lqr import design_lqr
from slung_drake.systems.prediction_plant import SlungLoadPredictionPlant

__all__ = ["LoopAnalysis", "analyse_loops"]

_ANGLES = (PredictionState.PHI, PredictionState.THETA)  # per body axis x, y: its angle ...
_RATES = (Input.PHI_DOT, Input.THETA_DOT)               # ... and the command of its rate


@dataclass(frozen=True)
class LoopAnalysis:
    """Eigenvalues [1/s] of the ideal and the cascaded closed loops, and the inner loop's."""

    ideal: np.ndarray      #: (12,) eigenvalues of A - B K
    cascaded: np.ndarray   #: (16,) with the attitude loop on roll and pitch
    inner: np.ndarray      #: (2,) poles of J s^2 + P D s + P about roll
    angle_gain: float      #: the LQR's gain from roll error to roll-rate command [1/s]

    @property
    def slowest_decay(self) -> tuple[float, float]:
        """``-max Re(lambda)`` of the ideal and of the cascaded loop [1/s] (> 0: stable)."""
        return float(-self.ideal.real.max()), float(-self.cascaded.real.max())

    @property
    def least_damping(self) -> tuple[float, float]:
        """Smallest damping ratio ``-Re / |lambda|`` of the ideal and the cascaded loop."""
        def worst(ev: np.ndarray) -> float:
            ev = ev[np.abs(ev) > 1e-9]
            return float(np.min(-ev.real / np.abs(ev)))
        return worst(self.ideal), worst(self.cascaded)

    def phase_lag_deg(self, frequency: float | None = None) -> float:
        """Phase lag [deg] of the attitude loop's tracking ``(P D s + P) / (J s^2 + P D s + P)``
        at ``frequency`` [rad/s] (default: the LQR's angle gain, the top-level angle loop's
        crossover)."""
        w = self.angle_gain if frequency is None else frequency
        a, b = np.poly(self.inner)[1:]  # s^2 + a s + b
        s = 1j * w
        return float(-np.degrees(np.angle((a * s + b) / (s * s + a * s + b))))


def analyse_loops(vehicle: VehicleParams | None = None, load: LoadParams | None = None,
                  env: EnvironmentParams | None = None, weights: CostWeights | None = None,
                  low_level: LowLevelSettings | None = None) -> LoopAnalysis:
    """The ideal and the cascaded closed loops at hover (module docstring)."""
    vehicle, load = vehicle or VehicleParams(), load or LoadParams()
    env, weights = env or EnvironmentParams(), weights or CostWeights()
    attitude = AttitudeController(vehicle, low_level or LowLevelSettings(), env=env)
    plant = SlungLoadPredictionPlant(vehicle, load, env)
    context = plant.CreateDefaultContext()
    context.SetContinuousState(plant.model.hover_state())
    plant.get_input_port(0).FixValue(context, plant.model.hover_input())
    linear = Linearize(plant, context)
    A, B = np.asarray(linear.A()), np.asarray(linear.B())
    K = design_lqr(vehicle, load, env, weights).K
    ideal = np.linalg.eigvals(A - B @ K)

    # Cascaded: x (12), body rates (p, q) (2), desired angles (2). The angles' rows of A, B
    # (phi_dot = u_0, theta_dot = u_1) are replaced by phi_dot = p, theta_dot = q.
    n = A.shape[0]
    big = np.zeros((n + 4, n + 4))
    big[:n, :n] = A - B @ K
    for axis, (row, rate) in enumerate(zip(_ANGLES, _RATES)):
        big[row, :] = 0.0
        big[row, n + axis] = 1.0                      # phi_dot = p
        inertia = vehicle.inertia[axis]
        p_gain, d_gain = attitude.proportional[axis], attitude.derivative[axis]
        command = -K[rate]                            # phi_dot_c = -K x
        big[n + axis, :n] = p_gain * d_gain * command / inertia
        big[n + axis, row] -= p_gain / inertia        # - P phi
        big[n + axis, n + 2 + axis] = p_gain / inertia   # + P phi_d
        big[n + axis, n + axis] = -p_gain * d_gain / inertia  # - P D p
        big[n + 2 + axis, :n] = command               # phi_d_dot = phi_dot_c
    cascaded = np.linalg.eigvals(big)
    return LoopAnalysis(ideal=ideal, cascaded=cascaded, inner=attitude.loop_poles()[0],
                        angle_gain=float(K[Input.PHI_DOT, PredictionState.PHI]))


def frequency_table(frequencies: tuple[float, ...] = (5.0, 10.0, 15.0, 20.0, 25.0, 40.0)
                    ) -> str:
    """A Markdown table of the cascade against the ideal loop for several roll/pitch w_n."""
    base = LowLevelSettings()
    ideal = analyse_loops(low_level=base)
    jx = VehicleParams().inertia[0]
    rows = ["| w_n rad/s | P N m/rad | P D N m s/rad | lag at the LQR's angle gain | "
            "slowest decay 1/s | least damping ratio |", "|---|---|---|---|---|---|"]
    rows.append(f"| ideal (rates realised at once) | – | – | 0° | {ideal.slowest_decay[0]:.3f} | "
                f"{ideal.least_damping[0]:.3f} |")
    for w in frequencies:
        settings = LowLevelSettings(attitude_frequency=w)
        result = analyse_loops(low_level=settings)
        p_gain = jx * w * w
        rows.append(f"| {w:g}{' (default)' if w == base.attitude_frequency else ''} | "
                    f"{p_gain:.1f} | {p_gain * 2 * settings.attitude_damping / w:.2f} | "
                    f"{result.phase_lag_deg():.1f}° | {result.slowest_decay[1]:.3f} | "
                    f"{result.least_damping[1]:.3f} |")
    paper = analyse_loops(low_level=LowLevelSettings.paper())
    rows.append(f"| paper era (P = 100, D = 1 s) | 100.0 | 100.00 | {paper.phase_lag_deg():.1f}° | "
                f"{paper.slowest_decay[1]:.3f} | {paper.least_damping[1]:.3f} |")
    return "\n".join(rows)


def write_report(path: str) -> None:
    """Write ``docs/attitude_loop.md``: the loop analysis with its table, regenerated."""
    from pathlib import Path

    settings = LowLevelSettings()
    analysis = analyse_loops(low_level=settings)
    jx = VehicleParams().inertia[0]
    text = _REPORT.format(
        table=frequency_table(), frequency=settings.attitude_frequency,
        damping=settings.attitude_damping, p_gain=jx * settings.attitude_frequency**2,
        pd_gain=2.0 * settings.attitude_damping * settings.attitude_frequency * jx,
        angle_gain=analysis.angle_gain, lag=analysis.phase_lag_deg(),
        ideal_fastest=float(np.abs(analysis.ideal).max()),
        band=settings.angle_error_max, windup=settings.windup_time,
        yaw_frequency=settings.yaw_frequency, yaw_damping=settings.yaw_damping)
    Path(path).write_text(text)


_REPORT = """# The low-level loop: attitude law, saturation, gains

*Generated by `python -m slung_drake.report.loop_analysis docs/attitude_loop.md` (`make docs`).*

The top-level controllers (NMPC, LQR) command roll rate, pitch rate and collective thrust; their
model takes the rates as inputs that act at once. Between them and the rotors sit the attitude
loop (`slung_drake.systems.attitude.AttitudeController`) and the mixer
(`slung_drake.systems.mixer.ControlMixer`, strategies in `slung_drake/control/allocation.py`).
Frames and signs: body x forward, y right, z down; physical torques (a positive torque accelerates
positively about its axis); thrust negative when it lifts (`docs/model.md#frames-units-and-signs`).

## Law

Per body axis, with the commanded Euler rates integrated into desired angles:

    tau = P (e + D (omega_d - omega)),   P = J w_n^2,   D = 2 zeta / w_n

so the rigid-body loop is `J s^2 + P D s + P` with natural frequency `w_n` and damping ratio
`zeta`, and the angle follows the integrated command with `(P D s + P) / (J s^2 + P D s + P)`.
Gains are set as (`w_n`, `zeta`) so that they carry over to another airframe.

## Saturation (what flying autopilots do; the paper's toolbox clipped rotor by rotor)

* **Mixer priorities** (`mixer = "priority"`, the default; PX4's sequential desaturation,
  ArduPilot's `output_armed_stabilizing`): roll and pitch first, fitted by giving up collective
  lift at the top of the motor range; yaw, which the rotors can barely produce, is scaled into
  what is left. `"airmode"` also adds lift at the bottom of the range. `"clip"` is the paper-era
  mixer. The demand given up is reported (`unmet_demand`).
* **Torque limit**: the attitude loop outputs only the torque the mixer can give (same strategy)
  and reports the share kept (`torque_scale`).
* **Anti-windup**: a desired angle more than {band:g} rad from the measured one is pulled back at
  1 / {windup:g} s, and a commanded rate pushing it further out is not fed forward, so the
  desired angles never run away from a vehicle that cannot follow.

## Choosing w_n: a loop analysis against the top-level loop

`slung_drake.report.loop_analysis` linearises the prediction model at hover with the paper's load,
closes the LQR (Table 4 weights, as read in `CostWeights`) once with ideal rates and once through
the attitude loop on roll and pitch (two more states per axis), and compares the closed loops. The
LQR stands in for the NMPC, whose unconstrained plan near hover is a finite-horizon LQR on the same
model and weights. The ideal loop's fastest pole is {ideal_fastest:.1f} rad/s; its gain from roll
error to roll-rate command is {angle_gain:.1f} 1/s, the top-level angle loop's crossover.

{table}

Below about 15 rad/s the cascade loses damping (at 5 rad/s it is unstable); from 20 rad/s on the
cascade keeps the ideal loop's least damping. Faster is not better: the torque a rate change
asks for is `P D = 2 zeta w_n J` per rad/s, and near hover with the paper's 1.5 kg load the
rotors can add only about 1.4 N m of roll or pitch torque while keeping the thrust. So the
default is the lowest frequency that keeps the top-level loop's damping:
**w_n = {frequency:g} rad/s, zeta = {damping:g}** (P = {p_gain:.1f} N m/rad, P D = {pd_gain:.2f}
N m s/rad; {lag:.1f} deg of phase lag at the angle-loop crossover). The paper-era gains have a
rate gain P D = 100 N m s/rad, which saturates the motors for any rate error above
about 0.014 rad/s.

Yaw: the rotors' reaction torques give only ~0.07 N m of yaw authority near hover, and the
top-level controllers assume yaw = 0 without commanding it, so the yaw loop is slow and well
damped: **w_n = {yaw_frequency:g} rad/s, zeta = {yaw_damping:g}**, sized so that ordinary yaw errors
(a few mrad) ask for less torque than the rotors have.
"""


if __name__ == "__main__":
    import sys

    if len(sys.argv) > 1:
        write_report(sys.argv[1])
    else:
        print(frequency_table())
