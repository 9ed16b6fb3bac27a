"""The LQR flying the prediction plant from hover with the load displaced (the foundation demo).

``slung-drake lqr-demo`` runs :func:`run_lqr_demo`: quad at hover at 2 m altitude
(z = -2 m, z down), load displaced ``r0`` in +r and at rest, reference = hover with the load
straight below. Prints a summary table and writes a PNG of quad x, z and load r, s over time.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slung_drake.control.reference import ConstantReference
from slung_drake.layouts import NUM_PREDICTION_STATES, Input, PredictionState
from slung_drake.params import CostWeights, EnvironmentParams, LoadParams, VehicleParams
from slung_drake.physics.dynamics import PredictionModel
from slung_drake.simulation.metrics import settling_time
from slung_drake.simulation.prediction_loop import build_prediction_loop
from slung_drake.systems.lqr import LqrController, design_lqr

__all__ = ["LqrDemoResult", "simulate_lqr_prediction", "run_lqr_demo"]

@dataclass(frozen=True)
class LqrDemoResult:
    """Logged signals of one run: time (K,), state (K, 12, prediction-model layout), input
    u (K, 3), tension (K,)."""

    time: np.ndarray
    state: np.ndarray
    u: np.ndarray
    tension: np.ndarray

    def swing(self) -> np.ndarray:
        """Load swing radius sqrt(r^2 + s^2) [m] at each sample."""
        return np.hypot(self.state[:, PredictionState.R], self.state[:, PredictionState.S])


def simulate_lqr_prediction(initial_state: np.ndarray, duration: float,
                            vehicle: VehicleParams | None = None,
                            load: LoadParams | None = None,
                            env: EnvironmentParams | None = None,
                            weights: CostWeights | None = None,
                            log_period: float = 0.01) -> LqrDemoResult:
    """Simulate prediction plant + LQR (reference: hover at the initial position)."""
    vehicle, load = vehicle or VehicleParams(), load or LoadParams()
    env, weights = env or EnvironmentParams(), weights or CostWeights()
    model = PredictionModel.from_params(vehicle, load, env)
    hover = model.hover_state(initial_state[PredictionState.POSITION])
    loop = build_prediction_loop(vehicle, load, env,
                                 LqrController(design_lqr(vehicle, load, env, weights)),
                                 ConstantReference(hover), initial_state, log_period=log_period)
    result = loop.simulate(duration)
    return LqrDemoResult(time=result.time, state=result["state"], u=result["u"],
                         tension=result["cable_tension"][:, 0])


def run_lqr_demo(out_dir: Path, r0: float = 0.3, duration: float = 10.0) -> LqrDemoResult:
    """Run the demo, print the summary table, write ``lqr_demo.png`` into ``out_dir``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x0 = np.zeros(NUM_PREDICTION_STATES)
    x0[PredictionState.Z] = -2.0
    x0[PredictionState.R] = r0
    result = simulate_lqr_prediction(x0, duration)
    swing = result.swing()
    thrust = result.u[:, Input.THRUST]
    settle = settling_time(result.time, swing, 0.02)
    rows = [
        ("initial load offset r0", f"{r0:.3f} m"),
        ("final load swing", f"{swing[-1] * 100:.2f} cm"),
        ("swing < 2 cm from", "never" if settle is None else f"{settle:.2f} s"),
        ("max quad |x| excursion",
         f"{np.max(np.abs(result.state[:, PredictionState.X])):.3f} m"),
        ("max altitude error",
         f"{np.max(np.abs(result.state[:, PredictionState.Z] + 2.0)) * 100:.2f} cm"),
        ("thrust range", f"{thrust.min():.2f} .. {thrust.max():.2f} N"),
        ("min cable tension", f"{result.tension.min():.2f} N"),
    ]
    width = max(len(k) for k, _ in rows)
    print(f"LQR on the prediction plant, {duration:g} s from hover, load displaced {r0:g} m")
    for key, value in rows:
        print(f"  {key:<{width}}  {value}")

    out_dir.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 6), layout="constrained")
    t = result.time
    axes[0].plot(t, result.state[:, PredictionState.X], label="quad x")
    axes[0].plot(t, -result.state[:, PredictionState.Z], label="quad altitude (-z)")
    axes[0].set_ylabel("position [m]")
    axes[1].plot(t, result.state[:, PredictionState.R], label="load r")
    axes[1].plot(t, result.state[:, PredictionState.S], label="load s")
    axes[1].axhspan(-0.02, 0.02, color="0.85", label="±2 cm")
    axes[1].set_ylabel("load offset [m]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.4)
        ax.legend(loc="upper right")
    fig.suptitle("LQR damping a displaced slung load (prediction model)")
    path = out_dir / "lqr_demo.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"plot written to {path}")
    return result
