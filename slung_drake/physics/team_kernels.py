"""Compiled, batched kernels of the team prediction model for a team NMPC: f, RK4 end states,
their exact sensitivities, and the cable tensions with their Jacobians.

The model is :class:`slung_drake.physics.team_model.TeamPredictionModel` (its docstring has the
equations): inertial frame I z down, SI units, state and input in
:class:`slung_drake.layouts.TeamPredictionLayout`'s order (the payload's block, then each
vehicle's ``(x, y, z, vx, vy, vz, phi, theta)``; input ``(phi_dot, theta_dot, T)`` per
vehicle, T < 0 lifting), the Baumgarte term included exactly as there.

How the sensitivities are computed: forward-mode tangents
--------------------------------------------------------
Every quantity of f is carried as its value and its derivatives along K seed directions
(a row of K tangents), written out by hand in :func:`_rates` (dual numbers: the same
arithmetic as the complex step of :mod:`slung_drake.physics.jacobians` with the step's square
dropped, so exact to rounding, but the values, cosines, square roots and the N x N
factorisation are computed once instead of once per seed). The tensions' tangents come from
differentiating ``A t = b``: ``A dt = db - dA t``, one more solve with the same LDL'
factors, where ``dA t`` costs O(N) per seed (``sum_j dA_ij t_j`` through ``sum_j t_j n_j``
and ``sum_j t_j c_j``). The RK4 stages propagate the tangents with the values, so an
interval's end-state tangents are the exact derivatives of the RK4 map itself (A_k, B_k),
not of the flow. This measured faster than both the per-seed complex step (which repeats
every value and transcendental per seed) and stage-wise Jacobian products.

Exact structure used (fewer seeds): f is invariant to translating every body together, and
adding one velocity ``w`` to every body adds ``w`` to every position rate and changes nothing
else (the forces depend only on relative positions and velocities). Both hold for the RK4 map
as well (a common translation passes through every stage; a common velocity translates the
stages by ``c h w``), so the payload's position and velocity columns are not seeded:

* ``dx+/dx_payload,j = T_j - sum_i dx+/dp_i,j`` (``T_j``: ones at every body's position j),
* ``dx+/dv_payload,j = G_j + H T_j - sum_i dx+/dv_i,j`` (``G_j``: ones at every body's
  velocity j, ``H`` the interval's duration),

and for the tensions the same columns are minus the sums (no constant part). The seeds are
the remaining ``n - 6`` state columns and all ``3 N`` inputs.

The model's constants are arguments of the kernels (arrays), so :meth:`TeamKernels.set_model`
needs no recompile; the kernels are compiled for float64 with numba's disk cache, and
:func:`compile_kernels` compiles (or loads) them up front.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from slung_drake.physics.team_model import TeamPredictionModel

__all__ = ["TeamKernels", "compile_kernels"]

_VEHICLE = 8  # states per vehicle block
_INPUT = 3    # inputs per vehicle


# The kernels ---------------------------------------------------------------------------------
@njit(cache=True)
def _workspace(N, K):
    """The scratch arrays of :func:`_rates` for N cables and K seeds."""
    return (np.empty((3, 3)), np.empty((3, 3, 3)), np.empty((3, 3, K)),
            np.empty((N, 3)), np.empty((N, 3)), np.empty((N, 3)), np.empty(N),
            np.empty((N, N)), np.empty(N),
            np.empty((N, 3, K)), np.empty((N, 3, K)), np.empty((N, 3, K)),
            np.empty((3, K)), np.empty((3, K)), np.empty((3, K)))


@njit(cache=True, error_model="numpy")
def _rates(x, u, xd, ud, masses, arms, lengths, consts, rigid, work, f, fd, t, td):
    """f at one sample and its tangents along K seeds.

    Args:
        x (n,), u (3N,): state and input; xd (n, K), ud (3N, K): their tangents.
        masses (N,) [kg], arms (N, 3) [m] in B, lengths (N,) [m]; consts: ``(m [kg], J1, J2,
        J3 [kg m^2], g [m/s^2], w [rad/s])``; rigid: payload kind.
        work: :func:`_workspace` (N, K).
    Out:
        f (n,), fd (n, K): x_dot and its tangents; t (N,), td (N, K): tensions [N] and theirs.
    """
    N = masses.shape[0]
    K = xd.shape[1]
    R, Rp, dR, nv, cv, Te, b, Lf, Df, dn, dc, dTe, dal, Q, Qc = work
    m, J0, J1, J2, g, w = consts[0], consts[1], consts[2], consts[3], consts[4], consts[5]
    base, ivel = (12, 6) if rigid else (6, 3)
    om0 = om1 = om2 = 0.0
    al0 = al1 = al2 = 0.0
    # Payload position rows.
    for r in range(3):
        f[r] = x[ivel + r]
        for k in range(K):
            fd[r, k] = xd[ivel + r, k]
    if rigid:
        cf, sf = math.cos(x[3]), math.sin(x[3])
        ct, st = math.cos(x[4]), math.sin(x[4])
        cp, sp = math.cos(x[5]), math.sin(x[5])
        om0, om1, om2 = x[9], x[10], x[11]
        # R = Rz(psi) Ry(theta) Rx(phi) and its partials along (phi, theta, psi).
        R[0, 0], R[0, 1], R[0, 2] = ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp
        R[1, 0], R[1, 1], R[1, 2] = ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp
        R[2, 0], R[2, 1], R[2, 2] = -st, sf * ct, cf * ct
        Rp[0, 0, 0], Rp[0, 0, 1], Rp[0, 0, 2] = 0.0, R[0, 2], -R[0, 1]
        Rp[0, 1, 0], Rp[0, 1, 1], Rp[0, 1, 2] = 0.0, R[1, 2], -R[1, 1]
        Rp[0, 2, 0], Rp[0, 2, 1], Rp[0, 2, 2] = 0.0, R[2, 2], -R[2, 1]
        Rp[1, 0, 0], Rp[1, 0, 1], Rp[1, 0, 2] = -st * cp, sf * ct * cp, cf * ct * cp
        Rp[1, 1, 0], Rp[1, 1, 1], Rp[1, 1, 2] = -st * sp, sf * ct * sp, cf * ct * sp
        Rp[1, 2, 0], Rp[1, 2, 1], Rp[1, 2, 2] = -ct, -sf * st, -cf * st
        Rp[2, 0, 0], Rp[2, 0, 1], Rp[2, 0, 2] = -R[1, 0], -R[1, 1], -R[1, 2]
        Rp[2, 1, 0], Rp[2, 1, 1], Rp[2, 1, 2] = R[0, 0], R[0, 1], R[0, 2]
        Rp[2, 2, 0], Rp[2, 2, 1], Rp[2, 2, 2] = 0.0, 0.0, 0.0
        for a in range(3):
            for c in range(3):
                for k in range(K):
                    dR[a, c, k] = (Rp[0, a, c] * xd[3, k] + Rp[1, a, c] * xd[4, k]
                                   + Rp[2, a, c] * xd[5, k])
        # alpha_0 = J^-1 (-omega x J omega) in B.
        g0, g1, g2 = (J1 - J2) / J0, (J2 - J0) / J1, (J0 - J1) / J2
        al0, al1, al2 = g0 * om1 * om2, g1 * om2 * om0, g2 * om0 * om1
        for k in range(K):
            dal[0, k] = g0 * (xd[10, k] * om2 + om1 * xd[11, k])
            dal[1, k] = g1 * (xd[11, k] * om0 + om2 * xd[9, k])
            dal[2, k] = g2 * (xd[9, k] * om1 + om0 * xd[10, k])
        # ZYX Euler rates (physics.frames.euler_rates_generic).
        yaw = om1 * sf + om2 * cf
        tn, sec2 = st / ct, 1.0 / (ct * ct)
        f[3] = om0 + yaw * tn
        f[4] = om1 * cf - om2 * sf
        f[5] = yaw / ct
        for k in range(K):
            dyaw = xd[10, k] * sf + xd[11, k] * cf + f[4] * xd[3, k]
            fd[3, k] = xd[9, k] + dyaw * tn + yaw * sec2 * xd[4, k]
            fd[4, k] = xd[10, k] * cf - xd[11, k] * sf - yaw * xd[3, k]
            fd[5, k] = dyaw / ct + yaw * st * sec2 * xd[4, k]
    # Cables: geometry, b and the tangents every later step needs.
    for i in range(N):
        o = base + _VEHICLE * i
        a0, a1, a2 = arms[i, 0], arms[i, 1], arms[i, 2]
        Mi = masses[i]
        r0 = r1 = r2 = 0.0              # R a_i
        wb0 = wb1 = wb2 = 0.0           # omega x a_i (B)
        hb0 = hb1 = hb2 = 0.0           # omega x (omega x a_i) (B)
        q0, q1, q2 = x[ivel], x[ivel + 1], x[ivel + 2]  # q_i_dot
        ce0 = ce1 = ce2 = 0.0           # centripetal R hb
        if rigid:
            r0 = R[0, 0] * a0 + R[0, 1] * a1 + R[0, 2] * a2
            r1 = R[1, 0] * a0 + R[1, 1] * a1 + R[1, 2] * a2
            r2 = R[2, 0] * a0 + R[2, 1] * a1 + R[2, 2] * a2
            wb0, wb1, wb2 = om1 * a2 - om2 * a1, om2 * a0 - om0 * a2, om0 * a1 - om1 * a0
            hb0, hb1, hb2 = om1 * wb2 - om2 * wb1, om2 * wb0 - om0 * wb2, om0 * wb1 - om1 * wb0
            q0 += R[0, 0] * wb0 + R[0, 1] * wb1 + R[0, 2] * wb2
            q1 += R[1, 0] * wb0 + R[1, 1] * wb1 + R[1, 2] * wb2
            q2 += R[2, 0] * wb0 + R[2, 1] * wb1 + R[2, 2] * wb2
            ce0 = R[0, 0] * hb0 + R[0, 1] * hb1 + R[0, 2] * hb2
            ce1 = R[1, 0] * hb0 + R[1, 1] * hb1 + R[1, 2] * hb2
            ce2 = R[2, 0] * hb0 + R[2, 1] * hb1 + R[2, 2] * hb2
        d0, d1, d2 = x[0] + r0 - x[o], x[1] + r1 - x[o + 1], x[2] + r2 - x[o + 2]
        e0, e1, e2 = q0 - x[o + 3], q1 - x[o + 4], q2 - x[o + 5]  # d_i_dot
        L = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        iL = 1.0 / L
        n0, n1, n2 = d0 * iL, d1 * iL, d2 * iL
        s = n0 * e0 + n1 * e1 + n2 * e2
        spd = e0 * e0 + e1 * e1 + e2 * e2
        c0 = c1 = c2 = 0.0
        if rigid:
            nb0 = R[0, 0] * n0 + R[1, 0] * n1 + R[2, 0] * n2
            nb1 = R[0, 1] * n0 + R[1, 1] * n1 + R[2, 1] * n2
            nb2 = R[0, 2] * n0 + R[1, 2] * n1 + R[2, 2] * n2
            c0, c1, c2 = a1 * nb2 - a2 * nb1, a2 * nb0 - a0 * nb2, a0 * nb1 - a1 * nb0
        cph, sph = math.cos(x[o + 6]), math.sin(x[o + 6])
        cth, sth = math.cos(x[o + 7]), math.sin(x[o + 7])
        u0, u1, u2 = cph * sth, -sph, cph * cth            # thrust direction e_i
        T = u[_INPUT * i + 2]
        iM = 1.0 / Mi
        f0, f1, f2 = ce0 - T * u0 * iM, ce1 - T * u1 * iM, ce2 - T * u2 * iM
        rad = (spd - s * s) * iL
        b[i] = (rad + n0 * f0 + n1 * f1 + n2 * f2 + c0 * al0 + c1 * al1 + c2 * al2
                + 2.0 * w * s + w * w * (L - lengths[i]))
        nv[i, 0], nv[i, 1], nv[i, 2] = n0, n1, n2
        cv[i, 0], cv[i, 1], cv[i, 2] = c0, c1, c2
        Te[i, 0], Te[i, 1], Te[i, 2] = T * u0, T * u1, T * u2
        # Vehicle position and angle rows.
        for r in range(3):
            f[o + r] = x[o + 3 + r]
        f[o + 6], f[o + 7] = u[_INPUT * i], u[_INPUT * i + 1]
        for k in range(K):
            for r in range(3):
                fd[o + r, k] = xd[o + 3 + r, k]
            fd[o + 6, k] = ud[_INPUT * i, k]
            fd[o + 7, k] = ud[_INPUT * i + 1, k]
        for k in range(K):
            dd0 = xd[0, k] - xd[o, k]
            dd1 = xd[1, k] - xd[o + 1, k]
            dd2 = xd[2, k] - xd[o + 2, k]
            de0 = xd[ivel, k] - xd[o + 3, k]
            de1 = xd[ivel + 1, k] - xd[o + 4, k]
            de2 = xd[ivel + 2, k] - xd[o + 5, k]
            dce0 = dce1 = dce2 = 0.0
            if rigid:
                dd0 += dR[0, 0, k] * a0 + dR[0, 1, k] * a1 + dR[0, 2, k] * a2
                dd1 += dR[1, 0, k] * a0 + dR[1, 1, k] * a1 + dR[1, 2, k] * a2
                dd2 += dR[2, 0, k] * a0 + dR[2, 1, k] * a1 + dR[2, 2, k] * a2
                do0, do1, do2 = xd[9, k], xd[10, k], xd[11, k]
                dw0, dw1, dw2 = do1 * a2 - do2 * a1, do2 * a0 - do0 * a2, do0 * a1 - do1 * a0
                de0 += (dR[0, 0, k] * wb0 + dR[0, 1, k] * wb1 + dR[0, 2, k] * wb2
                        + R[0, 0] * dw0 + R[0, 1] * dw1 + R[0, 2] * dw2)
                de1 += (dR[1, 0, k] * wb0 + dR[1, 1, k] * wb1 + dR[1, 2, k] * wb2
                        + R[1, 0] * dw0 + R[1, 1] * dw1 + R[1, 2] * dw2)
                de2 += (dR[2, 0, k] * wb0 + dR[2, 1, k] * wb1 + dR[2, 2, k] * wb2
                        + R[2, 0] * dw0 + R[2, 1] * dw1 + R[2, 2] * dw2)
                dh0 = do1 * wb2 - do2 * wb1 + om1 * dw2 - om2 * dw1
                dh1 = do2 * wb0 - do0 * wb2 + om2 * dw0 - om0 * dw2
                dh2 = do0 * wb1 - do1 * wb0 + om0 * dw1 - om1 * dw0
                dce0 = (dR[0, 0, k] * hb0 + dR[0, 1, k] * hb1 + dR[0, 2, k] * hb2
                        + R[0, 0] * dh0 + R[0, 1] * dh1 + R[0, 2] * dh2)
                dce1 = (dR[1, 0, k] * hb0 + dR[1, 1, k] * hb1 + dR[1, 2, k] * hb2
                        + R[1, 0] * dh0 + R[1, 1] * dh1 + R[1, 2] * dh2)
                dce2 = (dR[2, 0, k] * hb0 + dR[2, 1, k] * hb1 + dR[2, 2, k] * hb2
                        + R[2, 0] * dh0 + R[2, 1] * dh1 + R[2, 2] * dh2)
            dL = n0 * dd0 + n1 * dd1 + n2 * dd2
            dn0, dn1, dn2 = (dd0 - n0 * dL) * iL, (dd1 - n1 * dL) * iL, (dd2 - n2 * dL) * iL
            ds = dn0 * e0 + dn1 * e1 + dn2 * e2 + n0 * de0 + n1 * de1 + n2 * de2
            dspd = 2.0 * (e0 * de0 + e1 * de1 + e2 * de2)
            dc0 = dc1 = dc2 = 0.0
            if rigid:
                dnb0 = (dR[0, 0, k] * n0 + dR[1, 0, k] * n1 + dR[2, 0, k] * n2
                        + R[0, 0] * dn0 + R[1, 0] * dn1 + R[2, 0] * dn2)
                dnb1 = (dR[0, 1, k] * n0 + dR[1, 1, k] * n1 + dR[2, 1, k] * n2
                        + R[0, 1] * dn0 + R[1, 1] * dn1 + R[2, 1] * dn2)
                dnb2 = (dR[0, 2, k] * n0 + dR[1, 2, k] * n1 + dR[2, 2, k] * n2
                        + R[0, 2] * dn0 + R[1, 2] * dn1 + R[2, 2] * dn2)
                dc0, dc1, dc2 = a1 * dnb2 - a2 * dnb1, a2 * dnb0 - a0 * dnb2, a0 * dnb1 - a1 * dnb0
            dph, dth, dT = xd[o + 6, k], xd[o + 7, k], ud[_INPUT * i + 2, k]
            du0 = -sph * sth * dph + cph * cth * dth
            du1 = -cph * dph
            du2 = -sph * cth * dph - cph * sth * dth
            dTe0, dTe1, dTe2 = dT * u0 + T * du0, dT * u1 + T * du1, dT * u2 + T * du2
            db = ((dspd - 2.0 * s * ds) * iL - rad * iL * dL
                  + dn0 * f0 + dn1 * f1 + dn2 * f2
                  + n0 * (dce0 - dTe0 * iM) + n1 * (dce1 - dTe1 * iM) + n2 * (dce2 - dTe2 * iM)
                  + dc0 * al0 + dc1 * al1 + dc2 * al2 + 2.0 * w * ds + w * w * dL)
            if rigid:
                db += c0 * dal[0, k] + c1 * dal[1, k] + c2 * dal[2, k]
            dn[i, 0, k], dn[i, 1, k], dn[i, 2, k] = dn0, dn1, dn2
            dc[i, 0, k], dc[i, 1, k], dc[i, 2, k] = dc0, dc1, dc2
            dTe[i, 0, k], dTe[i, 1, k], dTe[i, 2, k] = dTe0, dTe1, dTe2
            td[i, k] = db
    # A = N N' / m + C J^-1 C' + diag(1 / M), factorised LDL' (lower triangle in Lf).
    im, iJ0, iJ1, iJ2 = 1.0 / m, 1.0 / J0, 1.0 / J1, 1.0 / J2
    for j in range(N):
        for i in range(j, N):
            v = (nv[i, 0] * nv[j, 0] + nv[i, 1] * nv[j, 1] + nv[i, 2] * nv[j, 2]) * im
            if rigid:
                v += (cv[i, 0] * cv[j, 0] * iJ0 + cv[i, 1] * cv[j, 1] * iJ1
                      + cv[i, 2] * cv[j, 2] * iJ2)
            if i == j:
                v += 1.0 / masses[i]
            for q in range(j):
                v -= Lf[i, q] * Lf[j, q] * Df[q]
            if i == j:
                Df[j] = v
            else:
                Lf[i, j] = v / Df[j]
    _ldl_solve(Lf, Df, b, t)
    # The tensions' tangents: A dt = db - dA t, dA t through P = sum t_j n_j, C = sum t_j c_j.
    P0 = P1 = P2 = C0 = C1 = C2 = 0.0
    for j in range(N):
        P0 += t[j] * nv[j, 0]
        P1 += t[j] * nv[j, 1]
        P2 += t[j] * nv[j, 2]
        C0 += t[j] * cv[j, 0]
        C1 += t[j] * cv[j, 1]
        C2 += t[j] * cv[j, 2]
    for k in range(K):
        for r in range(3):
            Q[r, k] = 0.0
            Qc[r, k] = 0.0
        for j in range(N):
            for r in range(3):
                Q[r, k] += t[j] * dn[j, r, k]
                Qc[r, k] += t[j] * dc[j, r, k]
        for i in range(N):
            td[i, k] -= ((dn[i, 0, k] * P0 + dn[i, 1, k] * P1 + dn[i, 2, k] * P2
                          + nv[i, 0] * Q[0, k] + nv[i, 1] * Q[1, k] + nv[i, 2] * Q[2, k]) * im)
            if rigid:
                td[i, k] -= ((dc[i, 0, k] * C0 + cv[i, 0] * Qc[0, k]) * iJ0
                             + (dc[i, 1, k] * C1 + cv[i, 1] * Qc[1, k]) * iJ1
                             + (dc[i, 2, k] * C2 + cv[i, 2] * Qc[2, k]) * iJ2)
    _ldl_solve_columns(Lf, Df, td)
    # Accelerations.
    f[ivel], f[ivel + 1], f[ivel + 2] = -P0 * im, -P1 * im, g - P2 * im
    if rigid:
        f[9], f[10], f[11] = al0 - C0 * iJ0, al1 - C1 * iJ1, al2 - C2 * iJ2
    for k in range(K):
        S0, S1, S2 = Q[0, k], Q[1, k], Q[2, k]
        for j in range(N):
            S0 += td[j, k] * nv[j, 0]
            S1 += td[j, k] * nv[j, 1]
            S2 += td[j, k] * nv[j, 2]
        fd[ivel, k], fd[ivel + 1, k], fd[ivel + 2, k] = -S0 * im, -S1 * im, -S2 * im
        if rigid:
            S0, S1, S2 = Qc[0, k], Qc[1, k], Qc[2, k]
            for j in range(N):
                S0 += td[j, k] * cv[j, 0]
                S1 += td[j, k] * cv[j, 1]
                S2 += td[j, k] * cv[j, 2]
            fd[9, k] = dal[0, k] - S0 * iJ0
            fd[10, k] = dal[1, k] - S1 * iJ1
            fd[11, k] = dal[2, k] - S2 * iJ2
    for i in range(N):
        o = base + _VEHICLE * i
        iM = 1.0 / masses[i]
        for r in range(3):
            f[o + 3 + r] = (Te[i, r] + t[i] * nv[i, r]) * iM
        f[o + 5] += g
        for k in range(K):
            for r in range(3):
                fd[o + 3 + r, k] = (dTe[i, r, k] + td[i, k] * nv[i, r] + t[i] * dn[i, r, k]) * iM


@njit(cache=True, error_model="numpy")
def _ldl_solve(Lf, Df, b, out):
    """``out = A^-1 b`` for ``A = L D L'`` (unit lower ``Lf``, diagonal ``Df``); (N,)."""
    N = b.shape[0]
    for i in range(N):
        v = b[i]
        for j in range(i):
            v -= Lf[i, j] * out[j]
        out[i] = v
    for i in range(N - 1, -1, -1):
        v = out[i] / Df[i]
        for j in range(i + 1, N):
            v -= Lf[j, i] * out[j]
        out[i] = v


@njit(cache=True, error_model="numpy")
def _ldl_solve_columns(Lf, Df, B):
    """:func:`_ldl_solve` of every column of B (N, K), in place."""
    N, K = B.shape
    for i in range(N):
        for j in range(i):
            for k in range(K):
                B[i, k] -= Lf[i, j] * B[j, k]
    for i in range(N - 1, -1, -1):
        iD = 1.0 / Df[i]
        for k in range(K):
            B[i, k] *= iD
        for j in range(i + 1, N):
            for k in range(K):
                B[i, k] -= Lf[j, i] * B[j, k]


@njit(cache=True, error_model="numpy")
def _rk4(x, u, xd, ud, h, substeps, masses, arms, lengths, consts, rigid, work, scratch):
    """``substeps`` RK4 steps of h [s] from x (n,) with tangents xd (n, K), in place, under u
    (3N,) with tangents ud held constant; ``scratch``: :func:`_rk4_scratch`."""
    xs, xsd, kk, kkd, acc, accd, t, td = scratch
    n, K = xd.shape
    for _ in range(substeps):
        for stage in range(4):
            at, atd = (x, xd) if stage == 0 else (xs, xsd)  # one call site: one inlined copy
            _rates(at, u, atd, ud, masses, arms, lengths, consts, rigid, work, kk, kkd, t, td)
            weight = 1.0 if stage == 0 or stage == 3 else 2.0
            ahead = 0.5 * h if stage < 2 else h
            for r in range(n):
                if stage == 0:
                    acc[r] = kk[r]
                else:
                    acc[r] += weight * kk[r]
                xs[r] = x[r] + ahead * kk[r]
                for k in range(K):
                    if stage == 0:
                        accd[r, k] = kkd[r, k]
                    else:
                        accd[r, k] += weight * kkd[r, k]
                    xsd[r, k] = xd[r, k] + ahead * kkd[r, k]
        for r in range(n):
            x[r] += (h / 6.0) * acc[r]
            for k in range(K):
                xd[r, k] += (h / 6.0) * accd[r, k]


@njit(cache=True)
def _rk4_scratch(n, N, K):
    """Stage state, stage rates, RK4 sum (values (n,), tangents (n, K)) and tensions."""
    return (np.empty(n), np.empty((n, K)), np.empty(n), np.empty((n, K)), np.empty(n),
            np.empty((n, K)), np.empty(N), np.empty((N, K)))


@njit(cache=True, error_model="numpy")
def _seed(seeded, m, xd, ud):
    """The unit tangents: seed j < len(seeded) is state column ``seeded[j]``, the rest the
    inputs in order (none where the tangents have no columns)."""
    xd[:, :] = 0.0
    ud[:, :] = 0.0
    if xd.shape[1] == 0:
        return
    for j in range(seeded.shape[0]):
        xd[seeded[j], j] = 1.0
    for j in range(m):
        ud[j, seeded.shape[0] + j] = 1.0


@njit(cache=True, error_model="numpy")
def _point_kernel(X, U, seeded, masses, arms, lengths, consts, rigid, jacobians):
    """f (M, n) and the tensions (M, N) at the rows of X (M, n), U (M, 3N) and, if
    ``jacobians``, the tensions' derivatives (M, N, n) and (M, N, 3N) (else (M, N, 0)), the
    payload's position and velocity columns minus the vehicles' sums (module docstring)."""
    M, n = X.shape
    m = U.shape[1]
    N = masses.shape[0]
    ns = seeded.shape[0]
    K = ns + m if jacobians else 0
    base, ivel = (12, 6) if rigid else (6, 3)
    F = np.empty_like(X)
    tens = np.empty((M, N))
    Tx = np.zeros((M, N, n if jacobians else 0))
    Tu = np.zeros((M, N, m if jacobians else 0))
    work = _workspace(N, K)
    xd, ud = np.empty((n, K)), np.empty((m, K))
    fd, td = np.empty((n, K)), np.empty((N, K))
    _seed(seeded, m, xd, ud)
    for c in range(M):
        _rates(X[c], U[c], xd, ud, masses, arms, lengths, consts, rigid, work, F[c], fd,
               tens[c], td)
        if jacobians:
            for r in range(N):
                for j in range(ns):
                    Tx[c, r, seeded[j]] = td[r, j]
                for j in range(m):
                    Tu[c, r, j] = td[r, ns + j]
                for j in range(3):
                    for i in range(N):  # a vehicle column's seed is its index less 6
                        o = base + _VEHICLE * i - 6
                        Tx[c, r, j] -= td[r, o + j]
                        Tx[c, r, ivel + j] -= td[r, o + 3 + j]
    return F, tens, Tx, Tu


@njit(cache=True, error_model="numpy")
def _interval_kernel(X, U, h, substeps, seeded, masses, arms, lengths, consts, rigid,
                     sensitivities):
    """``substeps`` RK4 steps of h [s] from every row of X (M, n) under the row of U (M, 3N)
    held constant: the end states (M, n) and, if ``sensitivities``, their derivatives with
    respect to the start state (M, n, n) and the input (M, n, 3N) (else (M, n, 0)), the
    payload's position and velocity columns from the translation and common-velocity
    invariances (module docstring)."""
    M, n = X.shape
    m = U.shape[1]
    N = masses.shape[0]
    ns = seeded.shape[0]
    K = ns + m if sensitivities else 0
    base, ivel = (12, 6) if rigid else (6, 3)
    duration = h * substeps
    Xn = np.empty_like(X)
    A = np.empty((M, n, n if sensitivities else 0))
    B = np.empty((M, n, m if sensitivities else 0))
    work, scratch = _workspace(N, K), _rk4_scratch(n, N, K)
    xd, ud = np.empty((n, K)), np.empty((m, K))
    for c in range(M):
        Xn[c] = X[c]
        _seed(seeded, m, xd, ud)
        _rk4(Xn[c], U[c], xd, ud, h, substeps, masses, arms, lengths, consts, rigid, work,
             scratch)
        if not sensitivities:
            continue
        for r in range(n):
            for j in range(ns):
                A[c, r, seeded[j]] = xd[r, j]
            for j in range(m):
                B[c, r, j] = xd[r, ns + j]
            for j in range(3):
                sp = 0.0
                sv = 0.0
                for i in range(N):  # a vehicle column's seed is its index less 6
                    sp += xd[r, base + _VEHICLE * i + j - 6]
                    sv += xd[r, base + _VEHICLE * i + 3 + j - 6]
                A[c, r, j] = -sp
                A[c, r, ivel + j] = -sv
        for j in range(3):  # + T_j and + G_j + H T_j
            A[c, j, j] += 1.0
            A[c, ivel + j, ivel + j] += 1.0
            A[c, j, ivel + j] += duration
            for i in range(N):
                o = base + _VEHICLE * i
                A[c, o + j, j] += 1.0
                A[c, o + 3 + j, ivel + j] += 1.0
                A[c, o + j, ivel + j] += duration
    return Xn, A, B


# The Python interface ------------------------------------------------------------------------
class TeamKernels:
    """Compiled f, RK4 and sensitivities of one :class:`TeamPredictionModel` (module
    docstring). Every method is batched over M samples (rows): states X (M, n) and inputs U
    (M, 3N) in the model's layout, SI units, frame I z down.

    The model's constants are passed to the kernels as arrays, so :meth:`set_model` (or
    assigning :attr:`model`) with another model of the same N and payload kind needs no
    recompile.
    """

    def __init__(self, model: TeamPredictionModel) -> None:
        self._num_vehicles, self._rigid = model.num_vehicles, model.rigid
        layout = model.layout
        unseeded = {*range(layout.size)[layout.payload_position],
                    *range(layout.size)[layout.payload_velocity]}
        #: State columns seeded in the sensitivities: all but the payload's position and
        #: velocity (module docstring), sorted.
        self.seeded = np.array([c for c in range(layout.size) if c not in unseeded], np.int64)
        self.set_model(model)
        compile_kernels()

    @property
    def model(self) -> TeamPredictionModel:
        return self._model

    @model.setter
    def model(self, model: TeamPredictionModel) -> None:
        self.set_model(model)

    def set_model(self, model: TeamPredictionModel) -> None:
        """Use ``model``'s constants from now on; it must have the same number of vehicles
        and payload kind (the layout) as the first."""
        if (model.num_vehicles, model.rigid) != (self._num_vehicles, self._rigid):
            raise ValueError(f"a model of {model.num_vehicles} vehicles (rigid {model.rigid}); "
                             f"these kernels are for {self._num_vehicles} (rigid {self._rigid})")
        self._model = model
        self._constants = (np.array(model.vehicle_masses, float),
                           np.array(model.attachments, float).reshape(-1, 3),
                           np.array(model.cable_lengths, float),
                           np.array([model.payload_mass, *model.payload_inertia, model.gravity,
                                     model.baumgarte_rate], float),
                           bool(model.rigid))

    def _batch(self, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        layout = self._model.layout
        X = np.ascontiguousarray(np.atleast_2d(X), float)
        U = np.ascontiguousarray(np.atleast_2d(U), float)
        if X.shape[1] != layout.size or U.shape != (X.shape[0], layout.num_inputs):
            raise ValueError(f"states {X.shape} and inputs {U.shape}; expected (M, "
                             f"{layout.size}) and (M, {layout.num_inputs})")
        return X, U

    def derivatives(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """``x_dot = f(x, u)`` (M, n) at every row."""
        return _point_kernel(*self._batch(X, U), self.seeded, *self._constants, False)[0]

    def integrate(self, X: np.ndarray, U: np.ndarray, step: float, substeps: int
                  ) -> np.ndarray:
        """The end states (M, n) of ``substeps`` classical RK4 steps of ``step`` [s] from
        every row of X under the row of U held constant."""
        return _interval_kernel(*self._batch(X, U), float(step), int(substeps), self.seeded,
                                *self._constants, False)[0]

    def integrate_with_sensitivities(self, X: np.ndarray, U: np.ndarray, step: float,
                                     substeps: int
                                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`integrate`'s end states ``Xn`` (M, n) and their exact derivatives (to
        rounding) ``A = dXn/dX`` (M, n, n) and ``B = dXn/dU`` (M, n, 3N), of the RK4 map."""
        return _interval_kernel(*self._batch(X, U), float(step), int(substeps), self.seeded,
                                *self._constants, True)

    def tensions(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The cable tensions (M, N) [N] (the model assumes them positive)."""
        return _point_kernel(*self._batch(X, U), self.seeded, *self._constants, False)[1]

    def tensions_with_jacobians(self, X: np.ndarray, U: np.ndarray
                                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tensions ``t`` (M, N) [N] and their derivatives ``dt/dx`` (M, N, n) and
        ``dt/du`` (M, N, 3N)."""
        return _point_kernel(*self._batch(X, U), self.seeded, *self._constants, True)[1:]


def compile_kernels() -> None:
    """Compile the kernels now, or load them from numba's disk cache (a no-op once done in
    this process): :class:`TeamKernels` calls it when built, so no timed call (an NMPC step)
    pays for a compile. One specialisation serves every N and both payload kinds."""
    if _compiled:
        return
    X, U = np.zeros((1, 14)), np.zeros((1, 3))
    X[0, 2] = 1.0
    constants = (np.ones(1), np.zeros((1, 3)), np.ones(1), np.ones(6), False)
    seeded = np.arange(6, 14)
    for flag in (False, True):
        _point_kernel(X, U, seeded, *constants, flag)
        _interval_kernel(X, U, 0.1, 1, seeded, *constants, flag)
    _compiled.append(True)


_compiled: list[bool] = []  # non-empty once compile_kernels has run
