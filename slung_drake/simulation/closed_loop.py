"""The built closed loop (:class:`ClosedLoop`) and a simulation's logs (:class:`SimulationResult`).

:func:`slung_drake.simulation.wiring.build_closed_loop` builds a :class:`ClosedLoop`; this
module sets its initial conditions and simulates it. A team's loop
(:class:`slung_drake.simulation.team_wiring.TeamLoop`) shares the simulation
(:class:`SimulatedLoop`). Frames and units: the paper's inertial frame I (x forward, y right,
**z down**), SI units.

Integration
-----------
:meth:`ClosedLoop.simulate` uses Drake's error-controlled Runge-Kutta 3 integrator at
:data:`INTEGRATOR_ACCURACY` (1e-3) with its step capped at
``max_step = 2 / |fastest attitude-loop pole|`` (1.6 ms for the paper-era gains,
docs/model.md#paper-era-attitude-gains; :func:`integration_step_cap`). RK3 is stable on a
real pole ``lambda`` only for ``h |lambda| <= 2.51``; error control alone lets the stiff
attitude modes chatter near equilibrium (measured at hover: +-1.8 rad/s of rotor speed from a
numerically unstable yaw mode with 10 ms steps), the cap removes that. The accuracy was
chosen by ``benchmarks/integrator_study.py`` (docs/integration.md): on every bundled flight
the quad and the load stay within 1 mm of a Runge-Kutta 5 reference at accuracy 1e-9, with
fewer derivative evaluations than any fixed-step or other error-controlled scheme that does.

Logging
-------
Every logged signal (:data:`slung_drake.simulation.wiring.LOGGED_SIGNALS`) is recorded by a
``VectorLogSink`` publishing at a fixed ``log_period`` (default 0.01 s), so all logs share one
time grid. A logger publishes periodically, which also caps the integrator's step at
``log_period``. :meth:`ClosedLoop.simulate` returns a :class:`SimulationResult` of plain numpy
arrays.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import Context, Diagram, System
from pydrake.systems.primitives import VectorLogSink

from slung_drake.layouts import (
    NUM_PREDICTION_STATES,
    PREDICTION_STATE_NAMES,
    PredictionState,
    plant_and_load_states,
)
from slung_drake.physics.envelope import ModelEnvelopeError, StopReason

__all__ = ["ClosedLoop", "SimulatedLoop", "INTEGRATOR_ACCURACY", "SimulationResult",
           "integration_step_cap",
           "validated_initial_state"]

#: ``h |lambda|`` kept by the step cap, inside RK3's real-axis stability limit of 2.51.
_RK3_STABLE_STEP = 2.0
#: What Drake's error-controlled integrators say when a state runs away
# (slung_drake.physics.envelope).
_STEP_UNDERFLOW = "Error control wants to select step smaller than minimum allowed"
#: The RK3 integrator's target accuracy (Drake's Simulator would use 1e-4): see
#: docs/integration.md for the evidence.
INTEGRATOR_ACCURACY = 1e-3


def integration_step_cap(log_period: float, fastest_rate: float) -> float:
    """The integrator's step cap [s]: the log period [s], and ``2 / fastest_rate`` [1/s]."""
    return min(log_period, _RK3_STABLE_STEP / fastest_rate)


@dataclass(frozen=True)
class SimulationResult:
    """One simulation's logs as plain numpy arrays on a common time grid.

    ``time`` is (K,) [s]; ``signals[name]`` is (K, n) with one row per sample and the columns
    named by ``columns[name]`` (see :data:`slung_drake.simulation.wiring.LOGGED_SIGNALS` for units;
    controller diagnostics, when logged, are named after the controller's output ports).
    ``result["state"]`` is ``signals["state"]``; ``result.column("state", "z")`` is one column
    (K,).
    """

    time: np.ndarray
    signals: dict[str, np.ndarray]
    columns: dict[str, tuple[str, ...]]
    num_steps: int      #: integrator steps taken
    wall_time: float    #: wall-clock time of the simulation [s] (0 if not measured)
    #: why the run ended early (``stop_on_model_error``), or None if it flew to the end
    stopped: StopReason | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.signals:
            raise KeyError(f"no logged signal {name!r}; logged: {', '.join(self.signals)}")
        return self.signals[name]

    def column(self, signal: str, name: str) -> np.ndarray:
        """One named column of a logged signal, shape (K,)."""
        values = self[signal]
        names = self.columns[signal]
        if name not in names:
            raise KeyError(f"signal {signal!r} has no column {name!r}; columns: {names}")
        return values[:, names.index(name)]


@dataclass
class SimulatedLoop:
    """A built diagram with its named subsystems and loggers, simulated from its initial
    condition: what a single vehicle's :class:`ClosedLoop` and a team's loop
    (:class:`slung_drake.simulation.team_wiring.TeamLoop`) share. A subclass sets the
    initial conditions (:meth:`set_initial_conditions`)."""

    diagram: Diagram
    systems: dict[str, System]
    loggers: dict[str, VectorLogSink]
    columns: dict[str, tuple[str, ...]]  #: column names of every logged signal
    log_period: float          #: [s]
    max_step: float            #: integrator step cap [s] (:func:`integration_step_cap`)

    def create_context(self) -> Context:
        """A fresh diagram context, initialised (:meth:`set_initial_conditions`)."""
        context = self.diagram.CreateDefaultContext()
        self.set_initial_conditions(context)
        return context

    def set_initial_conditions(self, context: Context) -> None:
        raise NotImplementedError

    def create_simulator(self, context: Context | None = None,
                         max_step: float | None = None,
                         config: SimulatorConfig | None = None) -> Simulator:
        """A ``Simulator`` on ``context`` (default :meth:`create_context`) with the step cap
        and :data:`INTEGRATOR_ACCURACY`.

        Use this (not a bare ``Simulator``) when stepping the loop yourself: without the cap
        the stiff attitude modes chatter (module docstring). ``max_step`` [s] overrides
        ``self.max_step``; a context accuracy (``Context.SetAccuracy``) overrides the
        integrator's. ``config`` replaces the integrator wholesale (scheme, step,
        accuracy, error control: Drake's ``SimulatorConfig``); its ``max_step_size`` is used
        as given. A context without an accuracy gets the integrator's: the cable's witness
        functions need one (docs/slung_load.md#the-cable-as-it-is).
        """
        context = context if context is not None else self.create_context()
        if context.get_accuracy() is None:
            context.SetAccuracy(config.accuracy if config is not None else INTEGRATOR_ACCURACY)
        simulator = Simulator(self.diagram, context)
        if config is not None:
            ApplySimulatorConfig(config, simulator)
        else:
            integrator = simulator.get_mutable_integrator()
            integrator.set_maximum_step_size(self.max_step if max_step is None else max_step)
            integrator.set_target_accuracy(INTEGRATOR_ACCURACY)
        return simulator

    def simulate(self, duration: float, *, accuracy: float | None = None,
                 max_step: float | None = None, context: Context | None = None,
                 on_progress: Callable[[float], None] | None = None,
                 progress_chunks: int = 100,
                 stop_on_model_error: bool = False,
                 config: SimulatorConfig | None = None) -> SimulationResult:
        """Simulate from the initial condition (or ``context``) for ``duration`` [s].

        Args:
            duration: simulated time [s], > 0.
            accuracy: the error-controlled integrator's target accuracy
                (:data:`INTEGRATOR_ACCURACY` when None).
            max_step: integrator step cap [s]; ``self.max_step`` when None.
            context: start from this context instead of :meth:`create_context`.
            on_progress: called with the simulated time [s] after each of
                ``progress_chunks`` equal parts of the run (e.g. a progress bar).
            stop_on_model_error: a run that leaves the models' envelope (a block raises a
                :class:`~slung_drake.physics.envelope.ModelEnvelopeError`: gimbal lock; or the
                integrator gives up on a state that runs away) ends there instead of raising;
                the logs up to that instant are returned with a
                :class:`~slung_drake.physics.envelope.StopReason` in ``SimulationResult.stopped``.
                Every other exception propagates: it is a bug, not a flight event.
            config: the integrator as a Drake ``SimulatorConfig`` (:meth:`create_simulator`).
        """
        if not (math.isfinite(duration) and duration > 0.0):
            raise ValueError(f"duration = {duration!r} s is invalid; allowed: a finite number > 0")
        context = context if context is not None else self.create_context()
        if accuracy is not None:
            context.SetAccuracy(accuracy)
        simulator = self.create_simulator(context, max_step, config)
        start_wall = time.perf_counter()
        start = context.get_time()
        chunks = progress_chunks if on_progress is not None else 1
        stopped = None
        try:
            simulator.Initialize()
            for k in range(1, chunks + 1):
                simulator.AdvanceTo(start + duration * k / chunks)
                if on_progress is not None:
                    on_progress(context.get_time())
        # Drake re-raises it unchanged (slung_drake.physics.envelope)
        except ModelEnvelopeError as error:
            if not stop_on_model_error:
                raise
            stopped = StopReason.from_error(error, context.get_time())
        except RuntimeError as error:
            if not (stop_on_model_error and _STEP_UNDERFLOW in str(error)):
                raise
            stopped = StopReason(kind="integration_failure", time=float(context.get_time()),
                                 block=None, message=str(error).split("\n")[0])
        return self.result(context, simulator.get_integrator().get_num_steps_taken(),
                           time.perf_counter() - start_wall, stopped)

    def result(self, context: Context, num_steps: int = 0, wall_time: float = 0.0,
               stopped: StopReason | None = None) -> SimulationResult:
        """The logs held in ``context`` as a :class:`SimulationResult`."""
        logs = {name: logger.FindLog(context) for name, logger in self.loggers.items()}
        times = next(iter(logs.values())).sample_times().copy()
        signals = {}
        for name, log in logs.items():
            if log.num_samples() != times.size:
                raise RuntimeError(f"logger {name!r} has {log.num_samples()} samples, "
                                   f"expected {times.size} (loggers share one period)")
            signals[name] = log.data().T.copy()
        return SimulationResult(time=times, signals=signals, columns=dict(self.columns),
                                num_steps=num_steps, wall_time=wall_time, stopped=stopped)

    def controller_solve_times(self, result: SimulationResult) -> np.ndarray:
        """The controller's ``"solve_time"`` [s] of each of its periodic updates in ``result``.

        Needs ``controller_logs=True`` and a controller (subsystem ``"controller"``) with one
        periodic discrete update and an output ``"solve_time"`` (the NMPC, a team's
        geometric controller). The output is held between updates and a
        publish at an update instant runs before that update, so update k (at t_k) is read
        at the first sample in (t_k, t_k + period]; hence ``log_period <= period`` is required.
        """
        if "solve_time" not in result.signals:
            raise KeyError("no 'solve_time' logged: build with controller_logs=True and a "
                           "controller that has a 'solve_time' output")
        timing = self.systems["controller"].GetUniquePeriodicDiscreteUpdateAttribute()
        if timing is None:
            raise ValueError("the controller has no unique periodic discrete update")
        period, offset = timing.period_sec(), timing.offset_sec()
        if self.log_period > period * (1.0 + 1e-9):
            raise ValueError(f"log_period = {self.log_period:g} s exceeds the controller period "
                             f"{period:g} s; every update needs a sample")
        tol = 1e-9 * period
        updates = np.arange(offset, result.time[-1] - tol, period)
        samples = np.searchsorted(result.time, updates + tol, side="left")
        return result["solve_time"][samples, 0]


@dataclass(kw_only=True)
class ClosedLoop(SimulatedLoop):
    """One vehicle's closed loop: the built diagram, its named subsystems and loggers, and the
    initial condition (plant, load and attitude integrator set from it)."""

    initial_state: np.ndarray  #: (12,) prediction-model layout (slung_drake.layouts)
    cable_length: float        #: l [m], for validating initial conditions

    def set_initial_conditions(self, context: Context,
                               state: Sequence[float] | None = None) -> None:
        """Set plant, load and attitude integrator from a prediction-model state (12,;
        :attr:`initial_state` if None).

        The quad starts with the given position, inertial velocity and (phi, theta), yaw 0 and
        zero body rates; the load at offset (r, s) with rate (r_dot, s_dot)
        (:func:`slung_drake.layouts.plant_and_load_states`); the attitude integrator at the
        quad's (phi, theta), so the attitude loop starts without error; an estimator, if
        the diagram has one, from the same state (``SlungLoadEstimator.set_initial_estimate``).
        """
        x0 = validated_initial_state(self.initial_state if state is None else state,
                                     self.cable_length)
        plant_state, load_state = plant_and_load_states(x0)
        plant, load, attitude = (self.systems[k] for k in ("plant", "load", "attitude"))
        plant.GetMyMutableContextFromRoot(context).SetContinuousState(plant_state)
        load.set_offset(load.GetMyMutableContextFromRoot(context), load_state)
        attitude.set_desired_angles(attitude.GetMyMutableContextFromRoot(context),
                                    x0[PredictionState.PHI], x0[PredictionState.THETA])
        if "estimator" in self.systems:
            estimator = self.systems["estimator"]
            estimator.set_initial_estimate(estimator.GetMyMutableContextFromRoot(context), x0,
                                           self.cable_length)



def validated_initial_state(state: Sequence[float], cable_length: float) -> np.ndarray:
    """``state`` (prediction-model layout) as a (12,) array, refused unless finite with the
    load inside the cable's reach."""
    x0 = np.asarray(state, dtype=float)
    if x0.shape != (NUM_PREDICTION_STATES,) or not np.all(np.isfinite(x0)):
        raise ValueError(f"initial_state must be {NUM_PREDICTION_STATES} finite numbers in the "
                         f"prediction-model layout {PREDICTION_STATE_NAMES}; got {state!r}")
    r, s = x0[PredictionState.LOAD_OFFSET]
    if not r * r + s * s < cable_length**2:
        raise ValueError(f"initial_state load offset (r, s) = ({r:g}, {s:g}) m is invalid; "
                         f"allowed: r^2 + s^2 < l^2 = {cable_length**2:g} m^2")
    return x0
