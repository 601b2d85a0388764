"""Independent closed-form reference for planar two-link arms (numpy only, float64).

Nothing here calls dtl_jax, MJX or JAX: IK, Jacobian and its derivatives, inertia, Coriolis and
gravity are the textbook formulas (e.g. Craig, ch. 6; Spong, Hutchinson & Vidyasagar, sec. 7.3).
Link i has length l[i], mass m[i] at distance lc[i] from its joint and inertia I[i] about z there.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class TwoLink:
    l: tuple = (1.0, 1.0)
    lc: tuple = (0.5, 0.5)
    m: tuple = (1.0, 1.0)
    I: tuple = (1e-10, 1e-10)
    q_lo: tuple = (-np.pi / 6, 0.0)
    q_hi: tuple = (7 * np.pi / 6, 4 * np.pi / 5)
    vel: tuple = (0.8, 1.0)
    acc: tuple = (1.8, 1.6)
    tau: tuple = (0.5, 0.2)
    gravity: float = 0.0  # along -y of the arm's plane when the arm is vertical (g(q) != 0)

    def fk(self, q):
        l1, l2 = self.l
        return np.array([l1 * np.cos(q[0]) + l2 * np.cos(q[0] + q[1]), l1 * np.sin(q[0]) + l2 * np.sin(q[0] + q[1])])

    def ik(self, p):
        """The q2 >= 0 branch, q1 wrapped into its range; None if unreachable."""
        l1, l2 = self.l
        c2 = (p @ p - l1**2 - l2**2) / (2 * l1 * l2)
        if abs(c2) > 1:
            return None
        q2 = np.arccos(c2)
        q1 = np.arctan2(p[1], p[0]) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
        q1 = self.q_lo[0] + np.mod(q1 - self.q_lo[0], 2 * np.pi)
        return np.array([q1, q2])

    def jac(self, q):
        l1, l2 = self.l
        s1, c1, s12, c12 = np.sin(q[0]), np.cos(q[0]), np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
        return np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])

    def djac(self, q):
        """(2, 2, 2): dJ/dq_k stacked on the last axis."""
        l1, l2 = self.l
        s1, c1, s12, c12 = np.sin(q[0]), np.cos(q[0]), np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
        d1 = np.array([[-l1 * c1 - l2 * c12, -l2 * c12], [-l1 * s1 - l2 * s12, -l2 * s12]])
        d2 = np.array([[-l2 * c12, -l2 * c12], [-l2 * s12, -l2 * s12]])
        return np.stack([d1, d2], axis=-1)

    def mass(self, q):
        (l1, _), (a1, a2), (m1, m2), (I1, I2) = self.l, self.lc, self.m, self.I
        c2 = np.cos(q[1])
        m11 = m1 * a1**2 + I1 + m2 * (l1**2 + a2**2 + 2 * l1 * a2 * c2) + I2
        m12 = m2 * (a2**2 + l1 * a2 * c2) + I2
        m22 = m2 * a2**2 + I2
        return np.array([[m11, m12], [m12, m22]])

    def coriolis(self, q, qd):
        """C(q, qd) qd: centrifugal and Coriolis torques."""
        l1 = self.l[0]
        a2, m2 = self.lc[1], self.m[1]
        hq = -m2 * l1 * a2 * np.sin(q[1])
        return np.array([hq * (2 * qd[0] * qd[1] + qd[1] ** 2), -hq * qd[0] ** 2])

    def grav(self, q):
        (l1, _), (a1, a2), (m1, m2) = self.l, self.lc, self.m
        g = self.gravity
        c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
        return np.array([g * ((m1 * a1 + m2 * l1) * c1 + m2 * a2 * c12), g * m2 * a2 * c12])

    def in_gtl(self, q):
        return q is not None and all(self.q_lo[i] <= q[i] <= self.q_hi[i] for i in range(2)) and abs(np.sin(q[1])) > 1e-9

    def point(self, p, b):
        """f_lam, f_lamlam, h, g at p for direction b (2,), from eq. (12) and (15)."""
        q = self.ik(p)
        J = self.jac(q)
        fl = np.linalg.solve(J, b)
        Jdot = self.djac(q) @ fl
        fll = -np.linalg.solve(J, Jdot @ fl)
        h = self.mass(q) @ fll + self.coriolis(q, fl)
        return q, fl, fll, h, self.grav(q)

    def eps(self, p, b):
        """(eps, eps_v, eps_a, eps_t) with Theorem 2's T (requires |g| <= tau); inf outside the GTL."""
        q = self.ik(p)
        if not self.in_gtl(q):
            return np.inf, np.inf, np.inf, np.inf
        _, fl, fll, h, g = self.point(p, b)
        tau = np.asarray(self.tau)
        T = np.where(h > 0, np.abs(tau - g), np.abs(tau + g))
        ev = np.max(np.abs(fl) / np.asarray(self.vel))
        ea = np.sqrt(np.max(np.abs(fll) / np.asarray(self.acc)))
        et = np.sqrt(np.max(np.abs(h) / T))
        return max(ev, ea, et), ev, ea, et


def bisect(f, a, b, steps=80):
    """Root of a sign change of f in [a, b] (plain bisection)."""
    fa = f(a)
    for _ in range(steps):
        m = 0.5 * (a + b)
        if (f(m) > 0) == (fa > 0):
            a, fa = m, f(m)
        else:
            b = m
    return 0.5 * (a + b)


def dtl_reference(arm: TwoLink, d: float, v: float, spacing: float = 1e-3):
    """DTL(v) on the line y = d along x: dense-grid brackets of eps = 1/v, refined by bisection."""
    b = np.array([1.0, 0.0])
    R = sum(arm.l)
    lam = np.arange(-R, R + spacing, spacing)
    ok = np.array([arm.eps(np.array([x, d]), b)[0] <= 1 / v for x in lam])
    f = lambda x: arm.eps(np.array([x, d]), b)[0] - 1 / v  # noqa: E731
    edges = np.nonzero(np.diff(ok.astype(int)))[0]
    roots = [bisect(f, lam[i], lam[i + 1]) for i in edges]
    return list(zip(roots[0::2], roots[1::2]))


def speed_band(arm: TwoLink, p, b):
    """(v_min, v_max) feasible at p under all bounds, solved directly for u = v^2; None if empty.

    Joint i needs -tau_i <= u h_i + g_i <= tau_i: for h_i > 0, u in [(-tau-g)/h, (tau-g)/h]; for
    h_i < 0 the bounds swap; for h_i = 0, all u if |g_i| <= tau_i else none. Velocity and
    acceleration bounds cap u at 1/eps_v^2 and 1/eps_a^2.
    """
    q = arm.ik(p)
    if not arm.in_gtl(q):
        return None
    _, fl, fll, h, g = arm.point(p, b)
    tau = np.asarray(arm.tau)
    lo, hi = 0.0, min(1 / np.max(np.abs(fl) / np.asarray(arm.vel)) ** 2, 1 / np.max(np.abs(fll) / np.asarray(arm.acc)))
    for i in range(2):
        if h[i] > 0:
            a, c = (-tau[i] - g[i]) / h[i], (tau[i] - g[i]) / h[i]
        elif h[i] < 0:
            a, c = (tau[i] - g[i]) / h[i], (-tau[i] - g[i]) / h[i]
        else:
            a, c = (-np.inf, np.inf) if abs(g[i]) <= tau[i] else (np.inf, -np.inf)
        lo, hi = max(lo, a), min(hi, c)
    return (np.sqrt(lo), np.sqrt(hi)) if lo <= hi else None


def gtl_reference(arm: TwoLink, d: float, spacing: float = 1e-3):
    """GTL on the line y = d along x: dense-grid brackets of ``in_gtl`` of the closed-form IK
    (the q2 >= 0 branch), each refined by bisection of the predicate."""
    R = sum(arm.l)
    inside = lambda x: arm.in_gtl(arm.ik(np.array([x, d])))  # noqa: E731
    lam = np.arange(-R - spacing, R + 2 * spacing, spacing)
    ok = np.array([inside(x) for x in lam])
    roots = [bisect(lambda x: 1.0 if inside(x) else -1.0, lam[i], lam[i + 1]) for i in np.nonzero(np.diff(ok.astype(int)))[0]]
    return list(zip(roots[0::2], roots[1::2]))


def q1_on_x_line(lam, d: float = 1.3):
    """For l1 = l2 = 1 on the line x = -d along y (elbow q2 >= 0): the continuous q1(lam) =
    atan2(lam, -d) - q2 / 2 [rad] (atan2 unwrapped past pi), at lam [m] (a float or an array)."""
    return np.pi - np.arctan(lam / d) - 0.5 * np.arccos(np.clip((d**2 + lam**2 - 2.0) / 2.0, -1, 1))


def q1_level_on_x_line(level: float, d: float = 1.3) -> float:
    """The lam in [-sqrt(4 - d^2), 0] where :func:`q1_on_x_line` equals level, by bisection; q1
    falls from about 4.0 rad at the chord's left end to pi at lam = 0."""

    def q1(lam):
        return q1_on_x_line(lam, d)

    a, b = -np.sqrt(4 - d**2), 0.0
    assert q1(a) > level > q1(b)
    for _ in range(200):
        m = 0.5 * (a + b)
        a, b = (m, b) if q1(m) > level else (a, m)
    return 0.5 * (a + b)
