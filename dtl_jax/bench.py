"""Throughput of eps over (offset, lam) grids: dtl_jax's sweep against what a user would do instead.

Every method computes the same thing at the same points: IK along each line by continuation from
the layout's seed, f_lam and f_lamlam, M, bias and gravity, then eps (with the exact torque band).

Peers (float64, this machine's CPU):
- ``mujoco-c-loop``: a Python loop over MuJoCo's C API (mj_kinematics, mj_comPos, mj_jacSite for
  Newton; mj_crb and mj_fullM for M; mj_rne for the bias and gravity), f_lam and f_lamlam by central
  differences of converged Newton solutions at lam +- h.
- ``pinocchio-loop``: the same loop over Pinocchio (frame placements and Jacobians, crba, rnea).
- ``mujoco-batch``: MuJoCo's multithreaded ``mujoco.batch.Batch`` (all cores) over all lines at
  once, with vectorised Newton (batched numpy solves) stepping along lam.
- ``numpy-closed-form`` (the two-link arm only): closed-form IK, derivatives and dynamics, vectorised.

``run`` returns rows of points/s and prints a table; ``scripts/bench.py`` calls it.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import platform
import time
from pathlib import Path

import numpy as np

__all__ = ["run"]

#: Central-difference step for the peers' f_lam, f_lamlam [m]: truncation O(h^2) ~ 1e-6 relative,
#: rounding ~ 1e-16 / h^2 ~ 1e-10 relative (float64 Newton converged to 1e-13).
FD_STEP = 1e-3
#: Points per line in every benchmark grid.
LINE_POINTS = 1000
NEWTON_TOL = 1e-12
NEWTON_MAX = 30


@dataclasses.dataclass
class Problem:
    """The points: lines at ``offsets`` (the layout's normal), ``lam`` along each."""

    layout: object
    offsets: np.ndarray
    lam: np.ndarray

    @property
    def points(self) -> int:
        return self.offsets.size * self.lam.size


def _problem(layout, n: int) -> Problem:
    import dtl_jax

    gtl = dtl_jax.geometric_tracking_line(layout)
    a, b = max(gtl, key=lambda iv: iv[1] - iv[0])
    mid, half = 0.5 * (a + b), 0.4 * (b - a)  # well inside the GTL: every point is a full evaluation
    N = min(n, LINE_POINTS)
    L = max(1, n // N)
    d0 = layout.conveyor.offset
    spread = 0.02 * layout.robot.reach
    return Problem(layout, np.linspace(d0 - spread, d0 + spread, L), np.linspace(mid - half, mid + half, N))


# ---------------------------------------------------------------------------------------------
# eps from the parametric dynamics, vectorised in numpy (the same formulas as speed.point_speed)


def eps_numpy(fl, fll, M, bias, g, limits):
    """eps [s/m] for arrays (..., n), (..., n, n): f_lam, f_lamlam, M, bias(q, f_lam), g."""
    V, A, tau = (np.asarray(x, float) for x in limits)
    h = np.einsum("...ij,...j->...i", M, fll) + bias - g
    e_v = np.abs(fl) / V
    e_a = np.sqrt(np.abs(fll) / A)
    room = np.where(h >= 0, tau - g, tau + g)
    hold = np.abs(g) <= tau
    with np.errstate(divide="ignore", invalid="ignore"):
        e_t = np.where(room > 0, np.sqrt(np.abs(h) / np.where(room > 0, room, 1.0)), np.where((np.abs(h) > 0) | ~hold, np.inf, 0.0))
        u_lo = np.where(np.abs(h) > 0, np.maximum(np.abs(g) - tau, 0.0) / np.where(np.abs(h) > 0, np.abs(h), 1.0), np.where(hold, 0.0, np.inf))
    eps = np.max(np.concatenate([e_v, e_a, e_t], axis=-1), axis=-1)
    feasible = np.isfinite(eps) & (np.max(u_lo, axis=-1) * eps**2 <= 1.0)
    return np.where(feasible, eps, np.inf)


def _limits(layout):
    return layout.velocity, layout.acceleration, layout.torque


def _targets(layout):
    """Line feet, direction, the held rotation and the task rows of (pos; rot-vector) residuals."""
    from dtl_jax import speed

    c = layout.conveyor
    return np.asarray(c.origin, float), np.asarray(c.normal, float), np.asarray(c.direction, float), speed.tool_rotation(layout)


def _rotvec_err(R, R0):
    """Rotation vector of R R0^T, (..., 3): the same residual as ik.rotation_error, in numpy."""
    E = R @ np.swapaxes(R0, -1, -2)
    w = 0.5 * np.stack([E[..., 2, 1] - E[..., 1, 2], E[..., 0, 2] - E[..., 2, 0], E[..., 1, 0] - E[..., 0, 1]], -1)
    c = np.clip(0.5 * (np.trace(E, axis1=-2, axis2=-1) - 1.0), -1.0, 1.0)
    s = np.linalg.norm(w, axis=-1)
    ang = np.arctan2(s, c)
    scale = np.where(s > 1e-12, ang / np.where(s > 1e-12, s, 1.0), 1.0)
    # Within 1e-3 rad of a half turn w vanishes too: the axis from the symmetric part, as
    # ik.rotation_error takes it.
    B = (0.5 * (E + np.swapaxes(E, -1, -2)) - c[..., None, None] * np.eye(3)) / np.where(c < -0.5, 1.0 - c, 1.0)[..., None, None]
    i = np.argmax(np.diagonal(B, axis1=-2, axis2=-1), axis=-1)
    col = np.take_along_axis(B, i[..., None, None], axis=-1)[..., 0]
    col = col / np.sqrt(np.maximum(np.take_along_axis(col, i[..., None], axis=-1), 1e-30))
    col = np.where(np.sum(col * w, axis=-1, keepdims=True) < 0, -col, col)
    near = (c < -0.5) & (s * s < 1e-6)
    return np.where(near[..., None], ang[..., None] * col, w * scale[..., None])


# ---------------------------------------------------------------------------------------------
# Peers: per-point loops over MuJoCo C and Pinocchio


class _MujocoC:
    def __init__(self, layout):
        import mujoco

        self.mj = mujoco
        self.m = layout.robot.mj_model
        self.d = mujoco.MjData(self.m)
        self.sid = layout.robot.site_id
        self.n = self.m.nv
        self.jp = np.zeros((3, self.n))
        self.jr = np.zeros((3, self.n))
        self.M = np.zeros((self.n, self.n))

    def pose_jac(self, q):
        mj, m, d = self.mj, self.m, self.d
        d.qpos[:] = q
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        mj.mj_jacSite(m, d, self.jp, self.jr, self.sid)
        return d.site_xpos[self.sid], d.site_xmat[self.sid].reshape(3, 3), np.vstack([self.jp, self.jr])

    def dynamics(self, q, qd):
        mj, m, d = self.mj, self.m, self.d
        d.qpos[:] = q
        d.qvel[:] = 0.0
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        mj.mj_crb(m, d)
        mj.mj_fullM(m, d, self.M)
        mj.mj_comVel(m, d)  # cvel at qvel = 0: mj_rne reads it
        g = np.zeros(self.n)
        mj.mj_rne(m, d, 0, g)
        d.qvel[:] = qd
        mj.mj_comVel(m, d)
        bias = np.zeros(self.n)
        mj.mj_rne(m, d, 0, bias)
        return self.M.copy(), bias, g


class _Pinocchio:
    def __init__(self, layout):
        import pinocchio as pin

        self.pin = pin
        rob = layout.robot
        self.model = pin.buildModelFromMJCF(str(rob.mjcf))
        self.model.gravity.linear = np.asarray(rob.mj_model.opt.gravity, float)
        self.data = self.model.createData()
        self.fid = self.model.getFrameId(rob.mj_model.site(rob.site_id).name)
        self.n = self.model.nv

    def pose_jac(self, q):
        pin, model, data = self.pin, self.model, self.data
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacement(model, data, self.fid)
        J = pin.computeFrameJacobian(model, data, q, self.fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        T = data.oMf[self.fid]
        return T.translation, T.rotation, J

    def dynamics(self, q, qd):
        pin, model, data = self.pin, self.model, self.data
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        z = np.zeros(self.n)
        return M, pin.rnea(model, data, q, qd, z), pin.rnea(model, data, q, z, z)


def _starts(prob: Problem) -> np.ndarray:
    """(L, n) each line's IK solution at lam[0], by dtl_jax's homotopy from the seed (not timed:
    one solve per line, so that every method follows the same branch)."""
    import jax
    import jax.numpy as jnp

    from dtl_jax import ik, speed

    from dtl_jax.sweep import _lines

    lay = prob.layout
    rob = lay.robot
    dtype = jnp.result_type(float)
    line, feet = _lines(lay, prob.offsets, dtype)
    f = jax.jit(jax.vmap(lambda foot: ik.home(rob, line._replace(foot=foot), jnp.asarray(prob.lam[0], dtype), jnp.asarray(speed.seed_of(lay, rob), dtype))[0]))
    return np.asarray(f(feet), float)


def _loop_peer(backend_cls, prob: Problem, starts: np.ndarray):
    """eps at every point by a per-point Python loop (continuation along each line)."""
    lay = prob.layout
    rob = lay.robot
    be = backend_cls(lay)
    origin, normal, b, R0 = _targets(lay)
    rows = np.asarray(rob.task_rows)

    def newton(q, target):
        for _ in range(NEWTON_MAX):
            pos, R, J = be.pose_jac(q)
            r = np.concatenate([pos - target, _rotvec_err(R, R0)])[rows]
            if np.linalg.norm(r) < NEWTON_TOL:
                break
            q = q - np.linalg.solve(J[rows], r)
        return q

    eps = np.empty((prob.offsets.size, prob.lam.size))
    h = FD_STEP
    for i, d in enumerate(prob.offsets):
        q = starts[i]
        foot = origin + d * normal
        for j, lam in enumerate(prob.lam):
            q = newton(q, foot + lam * b)
            qp, qm = newton(q, foot + (lam + h) * b), newton(q, foot + (lam - h) * b)
            fl, fll = (qp - qm) / (2 * h), (qp - 2 * q + qm) / h**2
            M, bias, g = be.dynamics(q, fl)
            eps[i, j] = eps_numpy(fl[None], fll[None], M[None], bias[None], g[None], _limits(lay))[0]
    return eps


# ---------------------------------------------------------------------------------------------
# Peer: MuJoCo's batch engine


def _batch_peer(prob: Problem, starts: np.ndarray):
    import mujoco
    from mujoco import batch as mjbatch

    lay = prob.layout
    rob = lay.robot
    m = rob.mj_model
    n, L = m.nv, prob.offsets.size
    origin, normal, b, R0 = _targets(lay)
    rows = np.asarray(rob.task_rows)
    sid, body = rob.site_id, int(m.site_bodyid[rob.site_id])
    B = mjbatch.Batch(m, nsim=3 * L, nthread=0)  # lines x (lam, lam + h, lam - h)
    qpos, qvel = B.bind("qpos"), B.bind("qvel")
    xpos, xmat, Mcsr, bias_f = B.bind("site_xpos"), B.bind("site_xmat"), B.bind("M"), B.bind("qfrc_bias")
    rowadr, rownnz, colind = m.M_rowadr, m.M_rownnz, m.M_colind
    ii = np.concatenate([np.full(rownnz[r], r) for r in range(n)])
    jj = np.concatenate([colind[rowadr[r] : rowadr[r] + rownnz[r]] for r in range(n)])
    kk = np.concatenate([np.arange(rowadr[r], rowadr[r] + rownnz[r]) for r in range(n)])
    q0 = starts
    feet = origin[None, :] + prob.offsets[:, None] * normal[None, :]
    h = FD_STEP
    q = np.tile(q0, (3, 1))
    eps = np.empty((L, prob.lam.size))
    stage_pos = mujoco.mjtStage.mjSTAGE_POS.value
    for j, lam in enumerate(prob.lam):
        target = np.concatenate([feet + lam * b, feet + (lam + h) * b, feet + (lam - h) * b])
        q[L : 2 * L] = q[2 * L :] = q[:L]  # the +-h solves start from the line's previous solution
        for _ in range(NEWTON_MAX):
            qpos[:] = q
            B.forward(stage=stage_pos)
            jp, jr = B.jac(body, xpos[:, sid])
            r = np.concatenate([xpos[:, sid] - target, _rotvec_err(xmat[:, sid].reshape(-1, 3, 3), R0)], axis=1)[:, rows]
            if np.max(np.linalg.norm(r, axis=1)) < NEWTON_TOL:
                break
            J = np.concatenate([jp, jr], axis=1)[:, rows]
            q = q - np.linalg.solve(J, r[..., None])[..., 0]
        qc, qp, qm = q[:L], q[L : 2 * L], q[2 * L :]
        fl, fll = (qp - qm) / (2 * h), (qp - 2 * qc + qm) / h**2
        qpos[:L], qvel[:L] = qc, fl
        qpos[L : 2 * L], qvel[L : 2 * L] = qc, 0.0
        ids = np.arange(2 * L)
        B.forward(ids=ids, stage=mujoco.mjtStage.mjSTAGE_VEL.value)
        Md = np.zeros((L, n, n))
        Md[:, ii, jj] = Mcsr[:L, kk]
        Md[:, jj, ii] = Mcsr[:L, kk]
        eps[:, j] = eps_numpy(fl, fll, Md, bias_f[:L].copy(), bias_f[L : 2 * L].copy(), _limits(lay))
        qvel[:] = 0.0
    return eps


# ---------------------------------------------------------------------------------------------
# Peer: closed-form two-link (horizontal, point masses or rods: inertia from the MJCF)


def _twolink_closed_form(prob: Problem, starts=None, rcond_min: float = 1e-4):
    """eps over the problem's (offset, lam) grid in closed form, vectorised in numpy (float64).

    Everything a user of the paper's formulas would compute: IK on the seed's elbow branch, the
    joint ranges (q1 wrapped), reach and the singular set (the task Jacobian's reciprocal
    Frobenius condition number below ``rcond_min``, dtl_jax's float32 threshold) give inf, and
    elsewhere f_lam, f_lamlam by the explicit 2x2 inverse, M and the Coriolis terms, then eps.
    """
    lay = prob.layout
    m = lay.robot.mj_model
    l1 = float(m.body_pos[2][0])
    l2 = float(m.site_pos[lay.robot.site_id][0])
    m1, m2 = float(m.body_mass[1]), float(m.body_mass[2])
    c1, c2 = float(m.body_ipos[1][0]), float(m.body_ipos[2][0])
    I1, I2 = float(m.body_inertia[1][2]), float(m.body_inertia[2][2])
    lo, hi = lay.robot.q_lower, lay.robot.q_upper
    origin, normal, b, _ = _targets(lay)
    seed = np.asarray(lay.seed if lay.seed is not None else (0.0, 1.0))
    elbow = np.sign(seed[1]) or 1.0
    P = origin[None, None, :2] + prob.offsets[:, None, None] * normal[None, None, :2] + prob.lam[None, :, None] * b[None, None, :2]
    x, y = P[..., 0], P[..., 1]
    c = (x**2 + y**2 - l1**2 - l2**2) / (2 * l1 * l2)
    reach = np.abs(c) <= 1
    q2 = elbow * np.arccos(np.clip(c, -1, 1))
    q1 = np.arctan2(y, x) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    q1 = np.where(np.isfinite(lo[0]), lo[0] + np.mod(q1 - np.nan_to_num(lo[0]), 2 * np.pi), q1)
    in_range = (q1 >= lo[0]) & (q1 <= hi[0]) & (q2 >= lo[1]) & (q2 <= hi[1])
    s1, k1, s12, k12 = np.sin(q1), np.cos(q1), np.sin(q1 + q2), np.cos(q1 + q2)
    j11, j12, j21, j22 = -l1 * s1 - l2 * s12, -l2 * s12, l1 * k1 + l2 * k12, l2 * k12
    det = j11 * j22 - j12 * j21
    fro2 = j11**2 + j12**2 + j21**2 + j22**2
    ok = reach & in_range & (np.abs(det) > rcond_min * fro2)  # 2x2: 1 / (|J| |J^-1|) = |det| / |J|^2
    inv = 1.0 / np.where(ok, det, 1.0)

    def solve(r1, r2):
        return (j22 * r1 - j12 * r2) * inv, (j11 * r2 - j21 * r1) * inv

    f1, f2 = solve(b[0], b[1])
    w1, w12 = f1, f1 + f2
    # J-dot f_lam: the centripetal terms of the two links.
    g1, g2 = solve(l1 * k1 * w1**2 + l2 * k12 * w12**2, l1 * s1 * w1**2 + l2 * s12 * w12**2)
    k2, s2 = np.cos(q2), np.sin(q2)
    a = m1 * c1**2 + I1 + m2 * (l1**2 + c2**2 + 2 * l1 * c2 * k2) + I2
    bm = m2 * (c2**2 + l1 * c2 * k2) + I2
    dm = m2 * c2**2 + I2
    hh = m2 * l1 * c2 * s2
    h1 = a * g1 + bm * g2 - hh * (2 * f1 * f2 + f2**2)
    h2 = bm * g1 + dm * g2 + hh * f1**2
    (V1, V2), (A1, A2), (T1, T2) = _limits(lay)
    # No gravity in the plane (g = 0): eps = max(|f_lam| / V, sqrt(|f_lamlam| / A), sqrt(|h| / T)).
    e = np.maximum.reduce([np.abs(f1) / V1, np.abs(f2) / V2, np.sqrt(np.abs(g1) / A1), np.sqrt(np.abs(g2) / A2), np.sqrt(np.abs(h1) / T1), np.sqrt(np.abs(h2) / T2)])
    return np.where(ok, e, np.inf)


def contour_problem(layout, n: int) -> Problem:
    """The paper's Fig. 4 grid at n x n points: offsets over [d_min, reach] (eq. (37): where the
    line meets the workspace), lam over [-reach, reach]: the whole workspace, a quarter of the
    points beyond reach."""
    R = float(layout.robot.reach)
    return Problem(layout, np.linspace(0.31 * R, R, n), np.linspace(-R, R, n))


# ---------------------------------------------------------------------------------------------


def _ours(prob: Problem, chunk_points: int | None, stride: int | None = None, devices=None, newton: str | None = None):
    import jax

    import dtl_jax
    from dtl_jax.sweep import _lines_per_chunk, default_chunk_points

    kw = dict(offsets=prob.offsets, lam=prob.lam, progress=False, chunk_points=chunk_points, stride=stride, devices=devices, newton=newton)
    devs = devices or jax.local_devices()
    lines_per_chunk = _lines_per_chunk(prob.offsets.size, max(1, (chunk_points or default_chunk_points(devs[0].platform)) // prob.lam.size), len(devs))
    warm = dict(kw, offsets=prob.offsets[: min(prob.offsets.size, lines_per_chunk)])
    t0 = time.perf_counter()
    dtl_jax.sweep(prob.layout, **warm)
    t_warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    s = dtl_jax.sweep(prob.layout, **kw)
    t = time.perf_counter() - t0
    run_warm = t * min(prob.offsets.size, lines_per_chunk) / prob.offsets.size
    return s.eps[0, 0], t, max(0.0, t_warm - run_warm)


PEERS = {
    "mujoco-c-loop": lambda p, s: _loop_peer(_MujocoC, p, s),
    "pinocchio-loop": lambda p, s: _loop_peer(_Pinocchio, p, s),
    "mujoco-batch": _batch_peer,
    "numpy-closed-form": _twolink_closed_form,
}


def run(layouts, sizes=(10**3, 10**4, 10**5, 10**6, 10**7), *, peers=tuple(PEERS), budget_s: float = 60.0, chunk_points: int | None = None, strides=(None,), newtons=(None,), device_counts=(None,), backends=("chain",), out: str | os.PathLike | None = None) -> list[dict]:
    """Measure eps throughput of ``dtl_jax.sweep`` and the peers; print a table, return its rows.

    Args:
        layouts: layout files (the two-link gets the closed-form peer too).
        sizes: point counts (lines of ``LINE_POINTS`` points).
        peers: names from ``PEERS`` to run beside dtl_jax.
        budget_s: a method is not run at a size its last measured speed says would take longer.
        chunk_points: passed to ``sweep``.
        strides: IK continuation strides to time (``sweep``'s ``stride``; None: its default); the
            first is the one the peers are compared with, the others are compared with it.
        newtons: Newton loops to time with each stride (``sweep``'s ``newton``: "while", "fixed";
            None: its default).
        backends: kinematics/dynamics backends to time (``Layout.with_backend``: "chain", "mjx").
        device_counts: shard each dtl_jax sweep over the first k local devices, for each k (None:
            all); ``chunk_points`` is then per device. The note gives the scaling efficiency
            (points/s on k devices over k times the points/s on the first count's) and whether the
            arrays equal the first count's bit for bit.
        out: also append the table (Markdown) to this file.

    Each row: layout, points, method, seconds, points_per_s, compile_s (dtl_jax), max relative
    difference of eps from dtl_jax's at the same points (where both are finite), note.
    """
    import jax
    import mujoco

    import dtl_jax

    rows = []
    for path in layouts:
        lay = dtl_jax.load_layout(path)
        speedest = {}
        for n in sizes:
            prob = _problem(lay, int(n))
            from dtl_jax import ik

            eps_ours = None
            for backend, stride, newton, k in itertools.product(backends, strides, newtons, device_counts):
                devices = None if k is None else jax.local_devices()[:k]
                if devices is not None and len(devices) < k:
                    continue  # fewer devices here
                eps, t, comp = _ours(dataclasses.replace(prob, layout=prob.layout.with_backend(backend)), chunk_points, stride, devices, newton)
                rel, note = 0.0, ""
                if eps_ours is None:
                    eps_ours, rate_one, k_one = eps, prob.points / t, len(devices or jax.local_devices())
                else:
                    rel, note = _compare(eps, eps_ours), f"{int(np.sum(np.isfinite(eps) != np.isfinite(eps_ours)))} points differ in GTL/DTL membership"
                    if len(device_counts) > 1:
                        ndev = len(devices or jax.local_devices())
                        same = "identical" if np.array_equal(eps, eps_ours, equal_nan=True) else "not identical"
                        note = f"{same} to the {k_one}-device arrays; scaling efficiency {(prob.points / t) / (rate_one * ndev / k_one):.2f}"
                dev = "" if k is None else f", {len(devices)} device{'s' if len(devices) > 1 else ''}"
                kind = (devices or jax.local_devices())[0].platform
                label = f"dtl_jax sweep ({kind}, {eps.dtype}, stride {stride or ik.default_stride(prob.lam.size, kind)}, newton {newton or ik.default_newton(kind)}, {backend}{dev})"
                rows.append(dict(layout=lay.name, points=prob.points, method=label, seconds=t, points_per_s=prob.points / t, compile_s=comp, rel_diff=rel, note=note))
                print(_fmt(rows[-1]), flush=True)
            starts = _starts(prob)
            for name in peers:
                if name == "numpy-closed-form" and lay.robot.n != 2:
                    continue
                if name in speedest and prob.points / speedest[name] > budget_s:
                    continue
                try:
                    t0 = time.perf_counter()
                    eps = PEERS[name](prob, starts)
                    t = time.perf_counter() - t0
                except ImportError as e:  # e.g. Pinocchio not installed (it is in the test extra)
                    rows.append(dict(layout=lay.name, points=prob.points, method=name, seconds=float("nan"), points_per_s=float("nan"), compile_s=None, rel_diff=None, note=f"not run: {e}"))
                    continue
                speedest[name] = prob.points / t
                rows.append(dict(layout=lay.name, points=prob.points, method=name, seconds=t, points_per_s=prob.points / t, compile_s=None, rel_diff=_compare(eps, eps_ours), note=""))
                print(_fmt(rows[-1]), flush=True)
    header = f"{platform.node()} | {platform.processor() or platform.machine()} | {os.cpu_count()} cores | jax {jax.__version__} on {jax.devices()[0].device_kind} | mujoco {mujoco.__version__} | {time.strftime('%Y-%m-%d')}"
    table = _table(rows, header)
    _emit(table, out)
    return rows


def run_contour(layout, n: int = 512, *, repeats: int = 7, out: str | os.PathLike | None = None) -> dict:
    """The paper arm's full-workspace contour map (``contour_problem``: n x n points, a quarter
    beyond reach) by ``dtl_jax.contour_map`` (the JAX default dtype) against the closed form in
    numpy (float64), best of ``repeats`` runs each, in this process. Returns and prints a row:
    seconds of each, their ratio, compile seconds, and the agreement (GTL membership, eps)."""
    import jax

    import dtl_jax

    lay = dtl_jax.load_layout(layout)
    prob = contour_problem(lay, n)
    kw = dict(progress=False)
    t0 = time.perf_counter()
    cm = dtl_jax.contour_map(lay, prob.offsets, prob.lam, **kw)
    first = time.perf_counter() - t0
    ours, ref = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        cm = dtl_jax.contour_map(lay, prob.offsets, prob.lam, **kw)
        ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        eps_ref = _twolink_closed_form(prob)
        ref.append(time.perf_counter() - t0)
    both = np.isfinite(cm.eps) & np.isfinite(eps_ref)
    rel = np.abs(cm.eps[both] - eps_ref[both]) / eps_ref[both]
    row = dict(layout=lay.name, points=prob.points, dtype=str(cm.eps.dtype), dtl_jax_s=min(ours), numpy_s=min(ref), ratio=min(ours) / min(ref),
               compile_s=first - min(ours), membership_differs=int(np.sum(np.isfinite(cm.eps) != np.isfinite(eps_ref))),
               median_rel_diff=float(np.median(rel)), rel_diff_above_1e_3=int(np.sum(rel > 1e-3)),
               xla_flags=os.environ.get("XLA_FLAGS", ""), backend=jax.default_backend())
    text = (f"\n{time.strftime('%Y-%m-%d')} | {platform.processor() or platform.machine()} | {os.cpu_count()} cores | jax {jax.__version__} | XLA_FLAGS={row['xla_flags']!r}\n\n"
            "| layout | points | dtl_jax contour_map [s] | closed-form numpy [s] | ratio | compile [s] | GTL membership differs | eps rel. diff: median, points > 1e-3 |\n"
            "|---|---:|---:|---:|---:|---:|---:|---|\n"
            f"| {row['layout']} ({row['dtype']}) | {row['points']} | {row['dtl_jax_s']:.3f} | {row['numpy_s']:.3f} | {row['ratio']:.2f}x | {row['compile_s']:.1f} | "
            f"{row['membership_differs']} | {row['median_rel_diff']:.1e}, {row['rel_diff_above_1e_3']} |")
    _emit(text, out)
    return row


#: The CLI queries of issue 16, run as new processes (each as a user types it).
ANSWER_QUERIES = {
    "dtl two-link": ["dtl", "{layouts}/paper_2link.toml", "--speed", "0.7"],
    "profile UR5e": ["profile", "{layouts}/ur5e_conveyor.toml", "--out", "{tmp}/p.png"],
    "optimise two-link": ["optimise", "{layouts}/paper_2link.toml", "--speed", "0.4", "--out", "{tmp}/best.toml"],
}


def run_answers(queries=None, *, repeats: int = 2, out: str | os.PathLike | None = None) -> list[dict]:
    """Wall time of CLI queries as new processes: with an empty program cache (the first run) and
    with the cache it left (warm runs, best of ``repeats``), each as a multiple of the time to
    import dtl_jax, jax and mujoco.mjx measured in the same run (best of three)."""
    import subprocess
    import sys
    import tempfile

    from dtl_jax.layout import bundled_layout

    layouts = bundled_layout("paper_2link").parent
    env = dict(os.environ)

    def timed(argv, cache_dir):
        t0 = time.perf_counter()
        subprocess.run(argv, check=True, capture_output=True, env=dict(env, DTL_JAX_CACHE_DIR=str(cache_dir)))
        return time.perf_counter() - t0

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        imp = min(timed([sys.executable, "-c", "import dtl_jax, jax, mujoco.mjx"], tmp) for _ in range(3))
        for name, args in (queries or ANSWER_QUERIES).items():
            cache_dir = Path(tmp) / name.replace(" ", "_")
            argv = [sys.executable, "-m", "dtl_jax.cli"] + [a.format(layouts=layouts, tmp=tmp) for a in args]
            first = timed(argv, cache_dir)
            warm = min(timed(argv, cache_dir) for _ in range(repeats))
            rows.append(dict(query=name, first_s=first, warm_s=warm, import_s=imp, first_x=first / imp, warm_x=warm / imp))
            print(rows[-1], flush=True)
    text = [f"\n{time.strftime('%Y-%m-%d')} | {platform.processor() or platform.machine()} | {os.cpu_count()} cores | import of dtl_jax, jax, mujoco.mjx: {imp:.2f} s\n",
            "| query (new process) | first run [s] | × import | warm run [s] | × import |", "|---|---:|---:|---:|---:|"]
    shown = {k: " ".join(a.format(layouts="layouts", tmp="OUT") for a in v) for k, v in (queries or ANSWER_QUERIES).items()}
    text += [f"| `dtl-jax {shown[r['query']]}` | {r['first_s']:.1f} | {r['first_x']:.1f} | {r['warm_s']:.2f} | {r['warm_x']:.2f} |" for r in rows]
    table = "\n".join(text)
    _emit(table, out)
    return rows


def placement_compile_seconds(layout, vary=("offset", "direction"), starts: int = 8) -> float:
    """Seconds of the first call of the placement program (``placement_objective`` at ``starts``
    placements, in this process, program cache off): its tracing and compilation, the cost a new
    robot or parameter set pays once (the call itself takes well under a second)."""
    import dtl_jax

    try:
        from dtl_jax import cache

        cache.disable_cache()
    except ImportError:  # a version before the cache (for a baseline run)
        pass
    lay = dtl_jax.load_layout(layout)
    f = dtl_jax.placement_objective(lay, vary=vary)
    theta = np.tile([[lay.conveyor.offset] + [0.0] * (len(vary) - 1)], (starts, 1))
    t0 = time.perf_counter()
    f(theta, speed=lay.conveyor.speed)
    return time.perf_counter() - t0


def _emit(table: str, out: str | os.PathLike | None) -> None:
    """Print a Markdown table and append it to ``out`` (if given)."""
    print(table)
    if out is not None:
        with open(out, "a") as f:
            f.write(table + "\n")


def _compare(eps, ref) -> float:
    """Largest relative difference of eps from ref where both are finite (nan where none is)."""
    both = np.isfinite(eps) & np.isfinite(ref)
    return float(np.max(np.abs(eps[both] - ref[both]) / ref[both])) if both.any() else float("nan")


def _fmt(r) -> str:
    comp = f" (compile {r['compile_s']:.1f} s)" if r.get("compile_s") else ""
    rel = f", eps differs by {r['rel_diff']:.1e}" if r.get("rel_diff") else ""
    return f"{r['layout']:>24} {r['points']:>9} {r['method']:<32} {r['points_per_s']:>12.4g} pt/s{comp}{rel} {r['note']}"


def _table(rows, header: str) -> str:
    lines = [f"\n{header}\n", "| layout | points | method | points/s | than dtl_jax | seconds | compile [s] | max rel. diff of eps |", "|---|---:|---|---:|---:|---:|---:|---:|"]
    ours = {(r["layout"], r["points"]): r["points_per_s"] for r in rows if r["method"].startswith("dtl_jax")}
    for r in rows:
        base = ours.get((r["layout"], r["points"]))
        ratio = ""
        if r["method"].startswith("dtl_jax"):
            ratio = "1"
        elif base and r["points_per_s"] == r["points_per_s"]:
            k = base / r["points_per_s"]
            ratio = f"{k:.3g}× slower" if k >= 1 else f"{1 / k:.3g}× faster"
        comp = "" if r.get("compile_s") is None else ("cached" if r["compile_s"] < 0.5 else f"{r['compile_s']:.1f}")
        rel = f"{r['rel_diff']:.1e}" if r.get("rel_diff") not in (None, 0.0) else ""
        lines.append(f"| {r['layout']} | {r['points']:.0e} | {r['method']} {r['note']} | {r['points_per_s']:.3g} | {ratio} | {r['seconds']:.3g} | {comp} | {rel} |")
    return "\n".join(lines)


def default_layouts() -> list[Path]:
    from dtl_jax.layout import bundled_layout

    return [bundled_layout("paper_2link"), bundled_layout("ur5e_conveyor")]


# ---------------------------------------------------------------------------------------------
# Placement search against a dense grid (scripts/optimise_bench.py)


def placement_cases() -> list[dict]:
    """The issue's two cases: the paper's two-link with the offset varied, and the six-axis layout
    with a 2-D offset (offset and height) and the direction's yaw varied."""
    from dtl_jax.layout import bundled_layout

    root = bundled_layout("paper_2link").parent
    return [
        dict(layout=root / "paper_2link.toml", speed=0.4, vary=("offset",), bounds={"offset": (-2.0, 2.0)}, grid=(2001,), starts=2, steps=20),
        dict(layout=root / "ur5e_conveyor.toml", speed=0.25, vary=("offset", "height", "direction"),
             bounds={"offset": (0.1, 0.8), "height": (-0.3, 0.5), "direction": (-1.4, 1.4)}, grid=(29, 29, 29), starts=8, steps=40),
    ]


def _grid_search(lay, speed, vary, bounds, counts):
    """Brute force: ``dtl_jax.sweep`` over the product of the parameter grids (heights as origins,
    yaws as directions, offsets as offsets), DTL length from the lam grid (spacing that of the
    search's lines). Returns (best params, best sampled length, eps evaluations, seconds)."""
    import dtl_jax
    from dtl_jax import optimise

    if "pitch" in vary:
        raise ValueError("the grid search covers offset, height and direction")
    axes = {k: np.linspace(*bounds[k], n) for k, n in zip(vary, counts)}
    org, b0, n0, h, d0 = optimise._frame_np(lay)
    heights = axes.get("height", np.zeros(1))
    yaws = axes.get("direction", np.zeros(1))
    offsets = axes.get("offset", np.array([d0[0]]))
    origins = org + heights[:, None] * h
    dirs = np.cos(yaws)[:, None] * b0 + np.sin(yaws)[:, None] * n0
    # One lam axis for every line: each line's search range is centred on the base's projection,
    # (base - origin) . b (heights and offsets are perpendicular to b), within |base - origin|.
    R = dtl_jax.tracking.search_half_width(lay.robot)
    far = float(np.linalg.norm(np.asarray(lay.robot.base) - org))
    spacing = 2 * R / (optimise.SEARCH_GRID - 1)
    lam = np.linspace(-R - far, R + far, int(round(2 * (R + far) / spacing)) + 1)
    spacing = lam[1] - lam[0]
    kw = dict(offsets=offsets, lam=lam, directions=dirs, origins=origins, progress=False)
    dtl_jax.sweep(lay, **dict(kw, offsets=offsets[:1], directions=dirs[:1], origins=origins[:1]))  # compile apart
    t0 = time.perf_counter()
    s = dtl_jax.sweep(lay, **kw)
    sec = time.perf_counter() - t0
    ok = s.in_gtl & (s.vbar >= speed) & (s.vmin <= speed)
    length = ok.sum(-1) * spacing  # (O, K, D)
    o, k, d = np.unravel_index(np.argmax(length), length.shape)
    vals = {"height": heights[o], "direction": yaws[k], "offset": offsets[d]}
    return {p: float(vals[p]) for p in vary}, float(length[o, k, d]), int(s.eps.size), sec


def run_placement(cases=None, *, out: str | os.PathLike | None = None) -> list[dict]:
    """Gradient search (``optimise_placement``) against a dense grid search over the same bounds:
    the best DTL length each finds (both re-evaluated exactly with ``dynamic_tracking_line``), the
    eps evaluations each used, and wall time (compile apart). Prints a Markdown table and returns
    its rows; ``out`` appends the table to a file."""
    import jax

    import dtl_jax
    from dtl_jax import optimise

    rows = []
    for c in cases or placement_cases():
        lay = dtl_jax.load_layout(c["layout"])
        g_params, g_sampled, g_evals, g_sec = _grid_search(lay, c["speed"], c["vary"], c["bounds"], c["grid"])
        g_exact = optimise.dtl_length(optimise.placement_layout(lay, g_params), c["speed"])
        kw = dict(vary=c["vary"], bounds=c["bounds"], starts=c["starts"], progress=False)
        t0 = time.perf_counter()
        optimise.optimise_placement(lay, c["speed"], steps=0, **kw)  # compile apart
        comp = time.perf_counter() - t0
        res = optimise.optimise_placement(lay, c["speed"], steps=c["steps"], **kw)
        o_evals = res.line_evaluations * optimise.eps_evaluations_per_line()
        rows.append(dict(layout=lay.name, vary=",".join(c["vary"]), method=f"grid {'x'.join(map(str, c['grid']))}", length=g_exact, sampled=g_sampled,
                         params=g_params, evals=g_evals, seconds=g_sec, compile_s=None))
        rows.append(dict(layout=lay.name, vary=",".join(c["vary"]), method=f"gradient ({c['starts']} starts x {c['steps']} steps)", length=res.dtl_length,
                         sampled=None, params=res.params, evals=o_evals, seconds=res.seconds, compile_s=comp))
        print(rows[-2], rows[-1], flush=True)
    lines = [f"\n{time.strftime('%Y-%m-%d')} | jax {jax.__version__} on {jax.devices()[0].device_kind} | {jnp_dtype()} | {os.cpu_count()} cores\n",
             "| layout | varied | method | best DTL length [m] | vs grid | eps evaluations | vs grid | seconds | compile [s] | best placement |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|---|"]
    for g, o in zip(rows[0::2], rows[1::2]):
        for r in (g, o):
            rel = "1" if r is g else f"{r['length'] / g['length']:.4f}"
            ev = "1" if r is g else f"{r['evals'] / g['evals']:.2%}"
            comp = "" if r["compile_s"] is None else f"{r['compile_s']:.0f}"
            pl = ", ".join(f"{k} {v:.4g}" for k, v in r["params"].items())
            lines.append(f"| {r['layout']} | {r['vary']} | {r['method']} | {r['length']:.4f} | {rel} | {r['evals']:.3g} | {ev} | {r['seconds']:.3g} | {comp} | {pl} |")
    table = "\n".join(lines)
    _emit(table, out)
    return rows


def jnp_dtype() -> str:
    import jax.numpy as jnp

    return str(jnp.result_type(float))
