"""The walker's equations of motion in the paper's own formulation (eqs. 1-12).

Each leg i has its own coordinates q_i = [x_i, z_i, theta_i, l_i2] (eq. 1): the
foot-arc centre, the leg angle and the telescopic length. The two legs are tied
together at the hip and the stance foot rolls without slipping; these are the
constraints of eqs. 5-7, enforced with multipliers (eqs. 2-4, 15). Leg 1 is the
stance leg, leg 2 the swing leg; the full state vector is

    y = [q_1 (4), q_2 (4), qdot_1 (4), qdot_2 (4), W_net, W_abs]

where W_net and W_abs accumulate the actuators' net and absolute work.

Every function here is plain numpy that numba compiles (``njit``). With the
environment variable NUMBA_DISABLE_JIT=1 the same source runs as plain Python,
which is the baseline of ``benchmarks/sim_speed.py``.

One module (about 550 lines) on purpose: eqs. 1-12 are one set of compiled functions that
call each other, read and checked against the paper together.
"""

from __future__ import annotations

import math

import numpy as np

from sim_model._jit import jit
from sim_model.control import desired_lengths
from sim_model.params import (
    P_G,
    P_HOLD,
    P_I1,
    P_I2,
    P_KD,
    P_KP,
    P_L3,
    P_L4,
    P_L5,
    P_L6,
    P_LHOLD,
    P_M1,
    P_M2,
    P_MC,
    P_MH,
    P_R,
    P_TAU0,
    P_TAU_ACT,
    P_THC,
    P_U1,
    P_U2,
    P_UEXT,
    P_UMAX,
)

N_Q = 8
N_Y = 2 * N_Q + 2
I_WNET = 16
I_WABS = 17
#: Indices of the telescopic lengths l_12, l_22 in q (the columns of S, eq. 4).
S_IDX = (3, 7)


@jit
def _add_point_mass(m, a0, s, b, phi, q, qd, g, M, h):
    """Add one point mass to a leg's M_i and h_i (eq. 1).

    The mass sits at (x, z) + (a0 + s*l) e(theta) + b e(theta + phi), with
    e(theta) = (sin theta, cos theta): its Jacobian columns are
    d/dx = (1, 0), d/dz = (0, 1), d/dtheta = a e' + b e_c', d/dl = s e.
    """
    th = q[2]
    a = a0 + s * q[3]
    st = math.sin(th)
    ct = math.cos(th)
    sc = math.sin(th + phi)
    cc = math.cos(th + phi)
    # Jacobian (2 x 4)
    jth_x = a * ct + b * cc
    jth_z = -a * st - b * sc
    jl_x = s * st
    jl_z = s * ct
    # velocity-product acceleration (Jdot qdot) plus gravity: m*J^T*(this) goes into h
    dth = qd[2]
    dl = qd[3]
    bx = 2.0 * s * dl * dth * ct - a * dth * dth * st - b * dth * dth * sc
    bz = -2.0 * s * dl * dth * st - a * dth * dth * ct - b * dth * dth * cc + g
    cols_x = (1.0, 0.0, jth_x, jl_x)
    cols_z = (0.0, 1.0, jth_z, jl_z)
    for i in range(4):
        h[i] += m * (cols_x[i] * bx + cols_z[i] * bz)
        for j in range(4):
            M[i, j] += m * (cols_x[i] * cols_x[j] + cols_z[i] * cols_z[j])


@jit
def leg_dynamics(q, qd, p, M, h):
    """M_i(q_i) and h_i(q_i, qdot_i) of one unconstrained leg (eq. 1), written into M, h."""
    M[:, :] = 0.0
    h[:] = 0.0
    g = p[P_G]
    l3 = p[P_L3]
    # m_2: telescopic part and foot, l_5 above the arc centre
    _add_point_mass(p[P_M2], p[P_L5], 0.0, 0.0, 0.0, q, qd, g, M, h)
    # m_1: outer leg, l_4 below the hip
    _add_point_mass(p[P_M1], l3 - p[P_L4], 1.0, 0.0, 0.0, q, qd, g, M, h)
    # half the hip mass at the hip
    _add_point_mass(0.5 * p[P_MH], l3, 1.0, 0.0, 0.0, q, qd, g, M, h)
    # counterweight on its arm
    if p[P_MC] > 0.0:
        _add_point_mass(p[P_MC], l3, 1.0, p[P_L6], p[P_THC], q, qd, g, M, h)
    # rod inertias: both bodies rotate with theta
    M[2, 2] += p[P_I1] + p[P_I2]


@jit
def system_dynamics(q, qd, p):
    """Block-diagonal M(q) and h(q, qdot) of both legs (eqs. 1, 3)."""
    M = np.zeros((N_Q, N_Q))
    h = np.zeros(N_Q)
    _system_dynamics_into(q, qd, p, M, h)
    return M, h


@jit
def _system_dynamics_into(q, qd, p, M, h):
    """``system_dynamics`` into given arrays (M's off-diagonal blocks are left untouched)."""
    leg_dynamics(q[0:4], qd[0:4], p, M[0:4, 0:4], h[0:4])
    leg_dynamics(q[4:8], qd[4:8], p, M[4:8, 4:8], h[4:8])


@jit
def _hip_rows(q, qd, p, J, Jdqd, row):
    """Eqs. 5-6: the hips of both legs coincide (rows ``row``, ``row``+1 of J)."""
    l3 = p[P_L3]
    for leg, sign in ((0, 1.0), (1, -1.0)):
        o = 4 * leg
        th = q[o + 2]
        r = l3 + q[o + 3]
        st = math.sin(th)
        ct = math.cos(th)
        dth = qd[o + 2]
        dl = qd[o + 3]
        J[row, o + 0] = sign
        J[row, o + 2] = sign * r * ct
        J[row, o + 3] = sign * st
        J[row + 1, o + 1] = sign
        J[row + 1, o + 2] = -sign * r * st
        J[row + 1, o + 3] = sign * ct
        Jdqd[row] += sign * (2.0 * dl * dth * ct - r * dth * dth * st)
        Jdqd[row + 1] += sign * (-2.0 * dl * dth * st - r * dth * dth * ct)


@jit
def _rolling_rows(leg, p, J, row):
    """Eq. 7 (or 11 for leg 2): x_i' = R theta_i', z_i' = 0; their Jdot qdot is zero."""
    o = 4 * leg
    J[row, o + 0] = 1.0
    J[row, o + 2] = -p[P_R]
    J[row + 1, o + 1] = 1.0


@jit
def constraint_jacobian(q, qd, p):
    """J(q) (4 x 8) of eqs. 5-7 and the velocity product Jdot(q, qdot) qdot."""
    J = np.zeros((4, N_Q))
    Jdqd = np.zeros(4)
    _constraint_jacobian_into(q, qd, p, J, Jdqd)
    return J, Jdqd


@jit
def _constraint_jacobian_into(q, qd, p, J, Jdqd):
    """``constraint_jacobian`` into given arrays; J's zero entries must already be zero
    (every call writes the same entries), Jdqd is reset here."""
    Jdqd[:] = 0.0
    _hip_rows(q, qd, p, J, Jdqd, 0)
    _rolling_rows(0, p, J, 2)


@jit
def impact_jacobian(q, p):
    """J_I(q) (6 x 8) of eq. 9: hip joint (5, 6), new stance foot rolling (11), locks (12)."""
    J = np.zeros((6, N_Q))
    scratch = np.zeros(6)
    _hip_rows(q, np.zeros(N_Q), p, J, scratch, 0)
    _rolling_rows(1, p, J, 2)
    J[4, S_IDX[0]] = 1.0
    J[5, S_IDX[1]] = 1.0
    return J


@jit
def _cholesky_blocks(M):
    """Cholesky factors of M's two 4 x 4 diagonal blocks (M is block diagonal, eq. 1)."""
    L = np.zeros((N_Q, N_Q))
    _cholesky_blocks_into(M, L)
    return L


@jit
def _cholesky_blocks_into(M, L):
    """``_cholesky_blocks`` into L (its upper triangle and off-diagonal blocks stay as they are)."""
    for o in (0, 4):
        _cholesky(M[o : o + 4, o : o + 4], L[o : o + 4, o : o + 4])


@jit
def _cholesky(A, L):
    n = A.shape[0]
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]


@jit
def _cho_solve(L, b, out, o, n):
    """Solve (L L^T) x = b on the block [o, o+n) of L, b and out."""
    for i in range(n):
        s = b[o + i]
        for k in range(i):
            s -= L[o + i, o + k] * out[o + k]
        out[o + i] = s / L[o + i, o + i]
    for i in range(n - 1, -1, -1):
        s = out[o + i]
        for k in range(i + 1, n):
            s -= L[o + k, o + i] * out[o + k]
        out[o + i] = s / L[o + i, o + i]


@jit
def _minv(L, b):
    """M^-1 b, leg by leg."""
    x = np.empty(N_Q)
    _cho_solve(L, b, x, 0, 4)
    _cho_solve(L, b, x, 4, 4)
    return x


@jit
def _dot(a, b):
    s = 0.0
    for k in range(a.size):
        s += a[k] * b[k]
    return s


@jit
def workspace():
    """The scratch arrays of ``accelerations_into``, allocated once per integration.

    A tuple (M, h, J, Jdqd, L, B, W, X, LX, jms, Y, F, G, r, acc, lam, u); the entries
    that the algebra leaves at zero are zero here and stay so.
    """
    return (
        np.zeros((N_Q, N_Q)),  # M
        np.zeros(N_Q),  # h
        np.zeros((4, N_Q)),  # J
        np.zeros(4),  # Jdqd
        np.zeros((N_Q, N_Q)),  # L: Cholesky factors of M's blocks
        np.zeros((7, N_Q)),  # B: right-hand sides J^T (4), e_l12, e_l22, h
        np.zeros((7, N_Q)),  # W = M^-1 B
        np.zeros((4, 4)),  # X = J M^-1 J^T
        np.zeros((4, 4)),  # LX: its Cholesky factor
        np.zeros((2, 4)),  # jms = (J M^-1 S)^T
        np.zeros((2, 4)),  # Y = X^-1 jms
        np.zeros((2, 2)),  # F (eq. 17)
        np.zeros(2),  # G (eq. 18)
        np.zeros(4),  # r
        np.zeros(N_Q),  # acc: qddot
        np.zeros(4),  # lam: the multipliers
        np.zeros(2),  # u: the forces
    )


@jit
def _decoupling(q, qd, p):
    """The terms of eqs. 15-18 that do not depend on u: W, the Cholesky factor of X, F, G.

    With X = J M^-1 J^T,

      lambda = X^-1 (-Jdot qdot - J M^-1 (S u - h))                  (eq. 15)
      qddot  = M^-1 (S u - h + J^T lambda)                            (eq. 3)
      l''    = S^T qddot = F u + G                                    (eq. 16)
      F = S^T M^-1 S - (J M^-1 S)^T X^-1 (J M^-1 S)                   (eq. 17)
      G = -S^T M^-1 h + (J M^-1 S)^T X^-1 (J M^-1 h - Jdot qdot)      (eq. 18)

    M is block diagonal, so every M^-1 is two 4 x 4 Cholesky solves; loops
    instead of BLAS calls, because BLAS overhead dominates at this size.
    W's rows are M^-1 J^T (4), M^-1 e_l12, M^-1 e_l22 and M^-1 h.
    """
    ws = workspace()
    _decoupling_into(q, qd, p, ws)
    _, _, J, Jdqd, _, _, W, _, LX, _, _, F, G, _, _, _, _ = ws
    return W, LX, J, Jdqd, F, G[0], G[1]


@jit
def _decoupling_into(q, qd, p, ws):
    """``_decoupling`` into a ``workspace()``: the same operations in the same order."""
    M, h, J, Jdqd, L, B, W, X, LX, jms, Y, F, G, r, _, _, _ = ws
    _system_dynamics_into(q, qd, p, M, h)
    _constraint_jacobian_into(q, qd, p, J, Jdqd)
    _cholesky_blocks_into(M, L)
    i1, i2 = S_IDX
    for c in range(4):
        B[c, :] = J[c, :]
    B[4, i1] = 1.0
    B[5, i2] = 1.0
    B[6, :] = h
    for c in range(7):
        _cho_solve(L, B[c], W[c], 0, 4)
        _cho_solve(L, B[c], W[c], 4, 4)
    # X = J M^-1 J^T and its Cholesky factor
    for a in range(4):
        for b in range(4):
            X[a, b] = _dot(J[a], W[b])
    _cholesky(X, LX)
    # Y[:, k] = X^-1 (J M^-1 S)[:, k]; (J M^-1 S)[c, k] = (M^-1 J^T)[S_k, c]
    for c in range(4):
        jms[0, c] = W[c, i1]
        jms[1, c] = W[c, i2]
    _cho_solve(LX, jms[0], Y[0], 0, 4)
    _cho_solve(LX, jms[1], Y[1], 0, 4)
    F[0, 0] = W[4, i1] - _dot(jms[0], Y[0])
    F[0, 1] = W[5, i1] - _dot(jms[0], Y[1])
    F[1, 0] = W[4, i2] - _dot(jms[1], Y[0])
    F[1, 1] = W[5, i2] - _dot(jms[1], Y[1])
    for c in range(4):
        r[c] = _dot(J[c], W[6]) - Jdqd[c]
    G[0] = -W[6, i1] + _dot(Y[0], r)
    G[1] = -W[6, i2] + _dot(Y[1], r)


@jit
def accelerations(t, q, qd, p):
    """qddot of eq. 3 under the control of eq. 19 (or the fixed forces of P_UEXT), with u
    and the multipliers lambda. See ``_decoupling`` for the algebra."""
    ws = workspace()
    u = accelerations_into(t, q, qd, p, ws)
    return ws[14], u, ws[15]


@jit
def accelerations_into(t, q, qd, p, ws):
    """``accelerations`` into a ``workspace()`` (qddot in ws[14], lambda in ws[15]);
    returns the forces u (ws[16], overwritten by the next call)."""
    _decoupling_into(q, qd, p, ws)
    F, G, u = ws[11], ws[12], ws[16]
    if p[P_UEXT] > 0.5:
        u[0] = p[P_U1]
        u[1] = p[P_U2]
    else:
        _control_input_into(t, q, qd, p, F, G[0], G[1], u)
    _forced_accelerations_into(ws)
    return u


@jit
def _forced_accelerations_into(ws):
    """Eqs. 15 and 3 under the forces ws[16], after ``_decoupling_into``: qddot into
    ws[14], lambda into ws[15]."""
    _, _, J, Jdqd, _, _, W, _, LX, _, _, _, _, r, acc, lam, u = ws
    # eq. 15 then eq. 3
    for k in range(N_Q):
        acc[k] = W[4, k] * u[0] + W[5, k] * u[1] - W[6, k]  # M^-1 (S u - h)
    for c in range(4):
        r[c] = -(_dot(J[c], acc) + Jdqd[c])
    _cho_solve(LX, r, lam, 0, 4)
    for k in range(N_Q):
        acc[k] += W[0, k] * lam[0] + W[1, k] * lam[1] + W[2, k] * lam[2] + W[3, k] * lam[3]


@jit
def linearising_force(q, qd, p, F, G0, G1, l1, v1, a1, l2, v2, a2):
    """Eqs. 19-20 for given setpoints: u = F^-1 (u_bar - G), clipped to +-u_max.

    u_bar = l_d'' + K_D (l_d' - l') + K_P (l_d - l); index 1 is the stance leg.
    """
    u = np.empty(2)
    _linearising_force_into(q, qd, p, F, G0, G1, l1, v1, a1, l2, v2, a2, u)
    return u


@jit
def _linearising_force_into(q, qd, p, F, G0, G1, l1, v1, a1, l2, v2, a2, u):
    """``linearising_force`` into u."""
    i1, i2 = S_IDX
    kp = p[P_KP]
    kd = p[P_KD]
    r0 = a1 + kd * (v1 - qd[i1]) + kp * (l1 - q[i1]) - G0
    r1 = a2 + kd * (v2 - qd[i2]) + kp * (l2 - q[i2]) - G1
    det = F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]
    u[0] = (F[1, 1] * r0 - F[0, 1] * r1) / det
    u[1] = (-F[1, 0] * r0 + F[0, 0] * r1) / det
    umax = p[P_UMAX]
    for k in range(2):
        u[k] = min(umax, max(-umax, u[k]))


@jit
def control_input(t, q, qd, p, F, G0, G1):
    """Eqs. 19-20 with the model's own setpoints (eq. 13 and the stance rule).

    The swing leg (leg 2) follows eq. 13 from the start of the step; the stance
    leg (leg 1) follows the rule ``stance_rule`` (see WalkerParams). Forces are
    clipped to +-u_max, after which l'' no longer equals u_bar.
    """
    u = np.empty(2)
    _control_input_into(t, q, qd, p, F, G0, G1, u)
    return u


@jit
def _control_input_into(t, q, qd, p, F, G0, G1, u):
    """``control_input`` into u."""
    (l1, v1, a1), (l2, v2, a2) = desired_lengths(t, p[P_TAU0], p[P_HOLD] > 0.5, p[P_LHOLD], p)
    _linearising_force_into(q, qd, p, F, G0, G1, l1, v1, a1, l2, v2, a2, u)


@jit
def length_accel_per_force(q, qd, p):
    """Eq. 17's F (2 x 2, stance leg then swing leg): the telescopic accelerations l''
    per unit leg force, with the constraints' reactions included (eq. 16)."""
    return _decoupling(q, qd, p)[4]


@jit
def board_force(q, qd, p, sp):
    """The virtual board's actuator loop: eqs. 14-20 at the measured state (q, qd) for
    the host's setpoints ``sp`` = [l, l', l''] of the stance leg then the swing leg."""
    _, _, _, _, F, G0, G1 = _decoupling(q, qd, p)
    return linearising_force(q, qd, p, F, G0, G1, sp[0], sp[1], sp[2], sp[3], sp[4], sp[5])


@jit
def accelerations_paper(t, q, qd, p):
    """The same accelerations as ``accelerations``, written literally as eqs. 14-19.

    Matrix inverses and products as the paper prints them: the readable
    statement of the model, a cross-check of the fast algebra, and (run as plain
    numpy) the baseline of the speed benchmark.
    """
    M, h = system_dynamics(q, qd, p)
    J, Jdqd = constraint_jacobian(q, qd, p)
    S = np.zeros((N_Q, 2))
    S[S_IDX[0], 0] = 1.0
    S[S_IDX[1], 1] = 1.0
    Minv = np.linalg.inv(M)
    Xinv = np.linalg.inv(J @ Minv @ J.T)  # X = J M^-1 J^T
    F = S.T @ Minv @ (M - J.T @ Xinv @ J) @ Minv @ S  # eq. 17
    G = (
        -S.T @ Minv @ h - S.T @ Minv @ J.T @ Xinv @ Jdqd + S.T @ Minv @ J.T @ Xinv @ J @ Minv @ h
    )  # eq. 18
    u = control_input(t, q, qd, p, F, G[0], G[1])  # eqs. 19-20
    lam = Xinv @ (-Jdqd - J @ Minv @ (S @ u - h))  # eq. 15
    qdd = Minv @ (S @ u - h + J.T @ lam)  # eq. 3
    return qdd, u, lam


@jit
def _derivative(qd, qdd, u, dy):
    dy[0:N_Q] = qd
    dy[N_Q : 2 * N_Q] = qdd
    p1 = u[0] * qd[S_IDX[0]]
    p2 = u[1] * qd[S_IDX[1]]
    dy[I_WNET] = p1 + p2
    dy[I_WABS] = abs(p1) + abs(p2)


@jit
def rhs(t, y, p, dy):
    """Write y' = [qdot, qddot, u.l', |u1 l1'| + |u2 l2'|] into ``dy``; return the forces u (N)."""
    q = y[0:N_Q]
    qd = y[N_Q : 2 * N_Q]
    qdd, u, _ = accelerations(t, q, qd, p)
    _derivative(qd, qdd, u, dy)
    return u


@jit
def rhs_mech(t, y, p, dy, ws):
    """The mechanical part of ``rhs``: y = [q, qdot] (16), y' = [qdot, qddot], with the
    scratch arrays ``ws`` of ``workspace()``; returns u (overwritten by the next call).

    The same equations; the work integrals, which nothing feeds back from, are left out
    (the Monte Carlo's outcome path needs only the motion)."""
    u = accelerations_into(t, y[0:N_Q], y[N_Q : 2 * N_Q], p, ws)
    acc = ws[14]
    for k in range(N_Q):
        dy[k] = y[N_Q + k]
        dy[N_Q + k] = acc[k]
    return u


@jit
def rhs_lag(t, y, p, dy, ws):
    """``rhs_mech`` with the actuators' first-order lag: y = [q, qdot, u1, u2] (18), the
    delivered forces (N, stance then swing) as states that follow the command c of eqs.
    14-20 (clipped to +-u_max) as u' = (c - u) / tau, tau = P_TAU_ACT > 0. The motion
    feels u, clipped to +-u_max as well (a no-op but for the integrator's overshoot: u
    tends to c, which is inside). Returns the delivered u (overwritten by the next call).
    """
    q = y[0:N_Q]
    qd = y[N_Q : 2 * N_Q]
    _decoupling_into(q, qd, p, ws)
    F, G, u = ws[11], ws[12], ws[16]
    _control_input_into(t, q, qd, p, F, G[0], G[1], u)  # the command c
    tau = p[P_TAU_ACT]
    umax = p[P_UMAX]
    for k in range(2):
        uk = min(umax, max(-umax, y[2 * N_Q + k]))
        dy[2 * N_Q + k] = (u[k] - uk) / tau
        u[k] = uk
    _forced_accelerations_into(ws)
    acc = ws[14]
    for k in range(N_Q):
        dy[k] = y[N_Q + k]
        dy[N_Q + k] = acc[k]
    return u


@jit
def rhs_paper(t, y, p, dy):
    """``rhs`` through ``accelerations_paper``."""
    q = y[0:N_Q]
    qd = y[N_Q : 2 * N_Q]
    qdd, u, _ = accelerations_paper(t, q, qd, p)
    _derivative(qd, qdd, u, dy)
    return u


@jit
def impact(q, qd_minus, p, new_stance_rate=0.0):
    """Eq. 10: qdot+ = (I - M^-1 J_I^T X_I^-1 J_I) qdot- (velocities only; q is continuous).

    ``new_stance_rate`` (m/s): the rate the new stance leg's telescopic joint (leg 2's,
    before relabelling) leaves the impact with, J_I qdot+ = (0, ..., rate), so
    qdot+ = qdot- - M^-1 J_I^T X_I^-1 (J_I qdot- - b). 0 is eq. 12's lock; the
    ``keep_stance_rate`` rule passes its commanded rate (``hybrid.new_stance_rate``)."""
    M, _ = system_dynamics(q, qd_minus, p)
    Minv = np.zeros((N_Q, N_Q))
    Minv[0:4, 0:4] = np.linalg.inv(M[0:4, 0:4])
    Minv[4:8, 4:8] = np.linalg.inv(M[4:8, 4:8])
    JI = impact_jacobian(q, p)
    MinvJt = Minv @ JI.T
    XI = JI @ MinvJt
    b = np.zeros(6)
    b[5] = new_stance_rate
    return qd_minus - MinvJt @ np.linalg.solve(XI, JI @ qd_minus - b)


@jit
def relabel(v):
    """Swap leg 1 and leg 2 blocks of a q or qdot vector (the swing leg becomes the stance leg)."""
    out = np.empty(N_Q)
    out[0:4] = v[4:8]
    out[4:8] = v[0:4]
    return out


@jit
def kinetic_energy(q, qd, p):
    M, _ = system_dynamics(q, qd, p)
    return 0.5 * qd @ (M @ qd)


@jit
def potential_energy(q, p):
    """Gravity potential of every point mass, zero at ground level."""
    g = p[P_G]
    l3 = p[P_L3]
    V = 0.0
    for leg in range(2):
        o = 4 * leg
        z = q[o + 1]
        th = q[o + 2]
        l = q[o + 3]
        ct = math.cos(th)
        V += p[P_M2] * g * (z + p[P_L5] * ct)
        V += p[P_M1] * g * (z + (l3 + l - p[P_L4]) * ct)
        V += 0.5 * p[P_MH] * g * (z + (l3 + l) * ct)
        V += p[P_MC] * g * (z + (l3 + l) * ct + p[P_L6] * math.cos(th + p[P_THC]))
    return V


@jit
def mechanical_energy(q, qd, p):
    return kinetic_energy(q, qd, p) + potential_energy(q, p)


@jit
def position_constraints(q, p, x0):
    """Residuals of the constraints whose derivatives are eqs. 5-7 (hip, rolling)."""
    r = np.empty(4)
    l3 = p[P_L3]
    r1 = l3 + q[3]
    r2 = l3 + q[7]
    r[0] = q[0] + r1 * math.sin(q[2]) - q[4] - r2 * math.sin(q[6])
    r[1] = q[1] + r1 * math.cos(q[2]) - q[5] - r2 * math.cos(q[6])
    r[2] = q[0] - p[P_R] * q[2] - x0
    r[3] = q[1] - p[P_R]
    return r
