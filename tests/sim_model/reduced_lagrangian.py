"""An independent model of the walker in reduced coordinates, for tests only.

The model of ``sim_model.dynamics`` uses 8 coordinates per robot (two legs of
4) tied together by multipliers. Here the constraints are solved by hand
instead: the stance foot rolls without slipping and the legs share the hip, so
4 coordinates are left,

    r = [theta_1, theta_2, l_1, l_2]

(stance angle, swing angle, stance and swing telescopic lengths). With
e(th) = (sin th, cos th) and x0 the stance contact point at theta_1 = 0:

- stance arc centre C1 = (x0 + R theta_1, R);
- hip H = C1 + (l_3 + l_1) e(theta_1);
- swing arc centre C2 = H - (l_3 + l_2) e(theta_2);
- per leg i: m_2 at C_i + l_5 e(theta_i), m_1 (including m_l) at
  C_i + (l_3 + l_i - l_4) e(theta_i), m_H / 2 at the hip, m_c at
  H + l_6 e(theta_i + theta_c), and a rotational inertia I_1 + I_2 about theta_i.

The Lagrangian L = T - V is built symbolically with sympy and Lagrange's
equations d/dt(dL/dr') - dL/dr = Q, with Q = [0, 0, u_1, u_2], are expanded to

    M_r(r) r'' + C(r, r') + dV/dr = Q(u).

Nothing here calls the project's mass matrix, bias or constraint functions.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from sim_model.params import WalkerParams

#: Order of the numeric parameter tuple every compiled function takes.
PARAM_NAMES = ("m1", "m2", "mH", "mc", "l3", "l4", "l5", "l6", "thc", "R", "g", "I")


def param_values(wp: WalkerParams) -> tuple[float, ...]:
    """The parameter tuple of ``PARAM_NAMES``, read from the dataclass fields (not ``to_array``)."""
    return (
        wp.m_1_kg + wp.m_l_kg,
        wp.m_2_kg,
        wp.m_H_kg,
        wp.m_c_kg,
        wp.l_3_m,
        wp.l_4_m,
        wp.l_5_m,
        wp.l_6_m,
        wp.theta_c_rad,
        wp.R_m,
        wp.g_m_s2,
        wp.I_1_kg_m2 + wp.I_2_kg_m2,
    )


def total_mass(wp: WalkerParams) -> float:
    """Sum of the point masses of the model below (both legs, hip, counterweights)."""
    m1, m2, mH, mc = param_values(wp)[:4]
    return 2.0 * (m1 + m2 + mc) + mH


@dataclass(frozen=True)
class ReducedModel:
    """Numeric functions lambdified from the symbolic reduced model.

    Every function takes (r, rd, params) with r, rd sequences of 4 floats and
    params the tuple of ``param_values``.
    """

    _mass_matrix: Any
    _bias: Any
    _gravity: Any
    _com_jac: Any
    _com_bias: Any
    _leg2_jac: Any
    _leg2_bias: Any
    _centres: Any
    _centres_jac: Any
    _energy: Any

    def mass_matrix(self, r, params) -> np.ndarray:
        """M_r(r) = d^2 T / dr'^2 (4 x 4)."""
        return np.array(self._mass_matrix(*r, *params), dtype=float)

    def bias(self, r, rd, params) -> np.ndarray:
        """C(r, r') + dV/dr: everything of Lagrange's equations but M_r r'' and Q."""
        c = np.array(self._bias(*r, *rd, *params), dtype=float).reshape(4)
        gv = np.array(self._gravity(*r, *params), dtype=float).reshape(4)
        return c + gv

    def accelerations(self, r, rd, u, params) -> np.ndarray:
        """r'' from M_r r'' = Q(u) - C - dV/dr, with Q = [0, 0, u_1, u_2]."""
        Q = np.array([0.0, 0.0, u[0], u[1]])
        return np.linalg.solve(self.mass_matrix(r, params), Q - self.bias(r, rd, params))

    def com_acceleration(self, r, rd, rdd, params) -> np.ndarray:
        """(x, z) acceleration of the whole robot's centre of mass."""
        J = np.array(self._com_jac(*r, *params), dtype=float)
        b = np.array(self._com_bias(*r, *rd, *params), dtype=float).reshape(2)
        return J @ np.asarray(rdd) + b

    def leg2_mass_acceleration(self, r, rd, rdd, params) -> np.ndarray:
        """sum over the swing leg's masses (m_2, m_1, m_H/2, m_c) of m_k * (x, z) acceleration."""
        J = np.array(self._leg2_jac(*r, *params), dtype=float)
        b = np.array(self._leg2_bias(*r, *rd, *params), dtype=float).reshape(2)
        return J @ np.asarray(rdd) + b

    def arc_centres(self, r, params, x0=0.0) -> np.ndarray:
        """[C1x, C1z, C2x, C2z] at r."""
        return np.array(self._centres(*r, x0, *params), dtype=float).reshape(4)

    def arc_centre_velocities(self, r, rd, params) -> np.ndarray:
        """d/dt [C1x, C1z, C2x, C2z], from the symbolic Jacobian."""
        return np.array(self._centres_jac(*r, *params), dtype=float) @ np.asarray(rd)

    def energy(self, r, rd, params) -> tuple[float, float]:
        """(T, V): kinetic and potential energy (V zero at ground level)."""
        T, V = self._energy(*r, *rd, *params)
        return float(T), float(V)


@functools.cache
def build() -> ReducedModel:
    """Derive the reduced equations of motion symbolically and lambdify them (a few seconds)."""
    th1, th2, l1, l2 = r = sp.symbols("theta_1 theta_2 l_1 l_2")
    rd = sp.symbols("dtheta_1 dtheta_2 dl_1 dl_2")
    m1, m2, mH, mc, l3, l4, l5, l6, thc, R, g, I_rot = prm = sp.symbols(PARAM_NAMES)
    x0 = sp.Symbol("x0")
    rv = sp.Matrix(r)
    rdv = sp.Matrix(rd)

    def e(th):
        return sp.Matrix([sp.sin(th), sp.cos(th)])

    C1 = sp.Matrix([x0 + R * th1, R])
    H = C1 + (l3 + l1) * e(th1)
    C2 = H - (l3 + l2) * e(th2)

    def leg_masses(C, th, length):
        return [
            (m2, C + l5 * e(th)),
            (m1, C + (l3 + length - l4) * e(th)),
            (mH / 2, C + (l3 + length) * e(th)),
            (mc, C + (l3 + length) * e(th) + l6 * e(th + thc)),
        ]

    leg1 = leg_masses(C1, th1, l1)
    leg2 = leg_masses(C2, th2, l2)
    masses = leg1 + leg2

    def velocity(pos):
        return pos.jacobian(rv) * rdv

    T = sum(m * (velocity(pos).T * velocity(pos))[0, 0] for m, pos in masses) / 2
    T += I_rot / 2 * (rd[0] ** 2 + rd[1] ** 2)
    V = sum(m * g * pos[1] for m, pos in masses)

    # Lagrange: d/dt dT/dr' = M r'' + (d(dT/dr')/dr) r', so
    # M r'' + [(d(dT/dr')/dr) r' - dT/dr] + dV/dr = Q
    p_T = sp.Matrix([sp.diff(T, v) for v in rd])
    M = p_T.jacobian(rdv)
    C = p_T.jacobian(rv) * rdv - sp.Matrix([sp.diff(T, v) for v in r])
    G = sp.Matrix([sp.diff(V, v) for v in r])

    def accel_terms(weighted_pos):
        """(Jacobian, velocity-product term) of a position: a = J r'' + b."""
        J = weighted_pos.jacobian(rv)
        b = (J * rdv).jacobian(rv) * rdv
        return J, b

    m_tot = 2 * (m1 + m2 + mc) + mH
    com = sum((m * pos for m, pos in masses), sp.zeros(2, 1)) / m_tot
    com_J, com_b = accel_terms(com)
    leg2_mom = sum((m * pos for m, pos in leg2), sp.zeros(2, 1))
    leg2_J, leg2_b = accel_terms(leg2_mom)
    centres = sp.Matrix([C1[0], C1[1], C2[0], C2[1]])

    def lam(args, expr):
        return sp.lambdify(args, expr, modules="numpy", cse=True)

    return ReducedModel(
        _mass_matrix=lam((*r, *prm), M),
        _bias=lam((*r, *rd, *prm), C),
        _gravity=lam((*r, *prm), G),
        _com_jac=lam((*r, *prm), com_J),
        _com_bias=lam((*r, *rd, *prm), com_b),
        _leg2_jac=lam((*r, *prm), leg2_J),
        _leg2_bias=lam((*r, *rd, *prm), leg2_b),
        _centres=lam((*r, x0, *prm), centres),
        _centres_jac=lam((*r, *prm), centres.jacobian(rv)),
        _energy=lam((*r, *rd, *prm), [T, V]),
    )


def full_state(r, rd, wp: WalkerParams, x0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """q, q' of the 8-coordinate model for reduced r, r' (stance contact at x0 when theta_1 = 0).

    Written out by hand from the geometry of the module docstring:
    C1' = (R th1', 0), H' = C1' + l1' e(th1) + (l3 + l1) th1' e'(th1) and
    C2' = H' - l2' e(th2) - (l3 + l2) th2' e'(th2), with e'(th) = (cos th, -sin th).
    """
    th1, th2, l1, l2 = (float(v) for v in r)
    w1, w2, v1, v2 = (float(v) for v in rd)
    l3, R = wp.l_3_m, wp.R_m

    def e(th):
        return np.array([math.sin(th), math.cos(th)])

    def de(th):
        return np.array([math.cos(th), -math.sin(th)])

    c1 = np.array([x0 + R * th1, R])
    hip = c1 + (l3 + l1) * e(th1)
    c2 = hip - (l3 + l2) * e(th2)
    c1d = np.array([R * w1, 0.0])
    hipd = c1d + v1 * e(th1) + (l3 + l1) * w1 * de(th1)
    c2d = hipd - v2 * e(th2) - (l3 + l2) * w2 * de(th2)
    q = np.array([c1[0], c1[1], th1, l1, c2[0], c2[1], th2, l2])
    qd = np.array([c1d[0], c1d[1], w1, v1, c2d[0], c2d[1], w2, v2])
    return q, qd
