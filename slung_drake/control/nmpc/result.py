"""What one NMPC solve returns, and the status codes reported on the controller's outputs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["STATUS_OK", "STATUS_ITERATION_LIMIT", "STATUS_TIME_LIMIT", "STATUS_SOLVER_FAILURE",
           "STATUS_NUMERICAL_ERROR", "STATUS_DIVERGED", "STATUS_BACKUP", "STATUS_NAMES",
           "SolveResult"]

STATUS_OK = 0               #: converged to the tolerances
STATUS_ITERATION_LIMIT = 1  #: stopped at max_iterations
STATUS_TIME_LIMIT = 2       #: stopped at the per-step time budget
STATUS_SOLVER_FAILURE = 3   #: the solver reported failure (infeasible, restoration failed, ...)
STATUS_NUMERICAL_ERROR = 4  #: non-finite values, integrator failure or an exception
STATUS_DIVERGED = 5         #: the linearisation point or the QP data left the model's domain
STATUS_BACKUP = 6           #: not solved: the load is where the model cannot hold it

STATUS_NAMES = {STATUS_OK: "ok", STATUS_ITERATION_LIMIT: "iteration limit",
                STATUS_TIME_LIMIT: "time limit", STATUS_SOLVER_FAILURE: "solver failure",
                STATUS_NUMERICAL_ERROR: "numerical error", STATUS_DIVERGED: "diverged",
                STATUS_BACKUP: "backup law (load outside the model)"}


@dataclass
class SolveResult:
    """A candidate plan and how it was obtained.

    ``X`` (N+1, 12) states and ``U`` (N, 3) inputs (SI, z down); ``iterations`` counts solver
    iterations (for Ipopt: constraint-Jacobian evaluations, which Ipopt does once per
    iteration plus once at the start, because Drake does not report Ipopt's count).
    """

    X: np.ndarray
    U: np.ndarray
    status: int
    iterations: int
    message: str = ""
    #: the largest component of the last Gauss-Newton step (rti) in SI units (the thrust's
    #: newtons dominate); NaN for the other solvers. An RTI iterate that still moves this much
    #: has not settled.
    step: float = float("nan")

    @property
    def ok(self) -> bool:
        return self.status == STATUS_OK
