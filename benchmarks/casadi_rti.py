"""What the CasADi peers of the NMPC benchmarks share (``nmpc_speed.py``,
``team_nmpc_speed.py``): CasADi set up for the project's any-scalar-type models, the RK4
interval on SX, and the "casadi-rti" solver, one full Gauss-Newton SQP step with HPIPM on
the stage structure (the acados recipe).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["setup_casadi", "rk4_function", "rti_solver", "rti_options"]


def setup_casadi() -> Any:
    """The ``casadi`` module, numpy ufuncs on SX enabled (the models call ``np.sqrt``,
    ``np.cos`` ... on their scalars); legacy and silent."""
    import casadi as ca
    try:
        ca.GlobalOptions.setNumpyMode(-1)
    except AttributeError:
        pass
    return ca


def rk4_function(ca: Any, f: Any, xs: Any, us: Any, h: float, substeps: int) -> Any:
    """``F(x, u)``: ``substeps`` classic RK4 steps of ``h`` [s] of ``x_dot = f(x, u)``, the
    input held (the project's rk4 integrator)."""
    xe = xs
    for _ in range(substeps):
        k1 = f(xe, us)
        k2 = f(xe + h / 2 * k1, us)
        k3 = f(xe + h / 2 * k2, us)
        k4 = f(xe + h * k3, us)
        xe = xe + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("F", [xs, us], [xe])


def rti_options(ca: Any, nlp: dict, stages: dict, extra_diagonal: np.ndarray | None = None,
                residual: Any = None) -> tuple[str, dict, dict]:
    """``(plugin, nlp, options)`` for ``ca.nlpsol``: ``sqpmethod`` limited to one full step
    (``max_iter=1``, no line search) with the Gauss-Newton Hessian (the cost's own, the
    constraints' curvature left out, plus ``diag(extra_diagonal)`` if given: a
    Levenberg-Marquardt term) and HPIPM with the stage structure ``stages`` (HPIPM's ``N``,
    ``nx``, ``nu``, ``ng``; variables and rows stage by stage). HPIPM needs ``inf=1e4``
    (with its default 1e8 every QP of nmpc_speed.py ran into its iteration limit). A cost with
    a nonlinear least-squares part ``|residual|^2`` (an SX vector, already inside
    ``nlp["f"]``) gets that part's Gauss-Newton Hessian ``2 J' J``, as the project's RTI."""
    w = nlp["x"]
    if residual is None:
        hessian = ca.hessian(nlp["f"], w)[0]
    else:
        J = ca.jacobian(residual, w)
        hessian = ca.hessian(nlp["f"] - ca.sumsqr(residual), w)[0] + 2 * ca.mtimes(J.T, J)
    if extra_diagonal is not None:
        hessian = hessian + ca.diag(extra_diagonal)
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", nlp["g"].shape[0])
    hess_lag = ca.Function("gauss_newton", [w, nlp["p"], lam_f, lam_g], [lam_f * hessian])
    return "sqpmethod", nlp, {
        "max_iter": 1, "max_iter_ls": 0, "error_on_fail": False, "hess_lag": hess_lag,
        "print_time": False, "print_header": False, "print_iteration": False,
        "print_status": False, "qpsol": "hpipm",
        "qpsol_options": {**stages, "inf": 1e4, "print_time": False, "error_on_fail": False}}


def rti_solver(ca: Any, name: str, nlp: dict, stages: dict,
               extra_diagonal: np.ndarray | None = None, residual: Any = None) -> Any:
    """The ``ca.nlpsol`` of :func:`rti_options`."""
    return ca.nlpsol(name, *rti_options(ca, nlp, stages, extra_diagonal, residual))
