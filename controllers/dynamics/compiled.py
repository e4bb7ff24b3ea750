"""The Table-1 recursion compiled: one numba call per control tick.

:func:`slotine_li_tick` is the same pass as :func:`controllers.dynamics.slotine_li.recursion`
(which stays as the readable numpy reference the tests compare against),
written for speed:

- one upward loop (eqs. 8-10: ``v``, ``w``, ``wd`` in each body's frame, and
  the sliding velocity ``e`` from the ``s`` given) and
  one downward loop (the link forces ``f``, their sums ``F``, the torques and
  the adaptation rates ``-P e^T f``), with every 6-vector a tuple of floats
  kept in registers and every transform in ``(E, r)`` form, never a 6x6
  matrix;
- the model, the gains and the workspace packed into a few preallocated
  arrays, because each array argument costs about 40 ns of numba dispatch;
- outputs written in place: ``out = [tau (n) | rate (p)]``.

:class:`CompiledSlotineLi` packs a :class:`~controllers.dynamics.tree.TreeModel` once
and has the same ``tick`` as :class:`~controllers.dynamics.slotine_li.SlotineLi`.
Compiled functions are cached on disk (``cache=True``), so only the first
process on a machine pays the compilation.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .slotine_li import ParameterLayout
from .tree import TreeModel

# Columns of the packed geometry, one row per body.
PARENT, TYPE, E_AFTER, R_AFTER, E_BEFORE, R_BEFORE, AXIS = 0, 1, 2, 11, 14, 23, 26
GEOMETRY_COLUMNS = 32
# Columns of the workspace, one row per body: the composed transform (E, r), v, w, wd, F and the spatial
# sliding velocity e.
W_E, W_R, W_V, W_W, W_WD, W_F, W_S = 0, 9, 12, 18, 24, 30, 36
WORKSPACE_COLUMNS = 42
# The constants: base acceleration (6), friction smoothing, rotor count, then kd (n), rotor map (m x n).
C_BASE, C_EPS, C_ROTORS, C_KD = 0, 6, 7, 8


def split_transform(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(E, r)`` of a motion transform ``X = [E 0; -E r x E]`` (eq. 42)."""
    E = X[:3, :3]
    rx = -E.T @ X[3:, :3]
    return E.copy(), np.array([rx[2, 1], rx[0, 2], rx[1, 0]])


def pack_geometry(model: TreeModel) -> np.ndarray:
    """The model's frames and axes, one row of :data:`GEOMETRY_COLUMNS` floats per body."""
    geometry = np.zeros((model.n, GEOMETRY_COLUMNS))
    for k in range(model.n):
        E_a, r_a = split_transform(model.X_after[k])
        E_b, r_b = split_transform(model.X_before[k])
        geometry[k, PARENT], geometry[k, TYPE] = model.parent[k], model.joint_type[k]
        geometry[k, E_AFTER : E_AFTER + 9], geometry[k, R_AFTER : R_AFTER + 3] = E_a.ravel(), r_a
        geometry[k, E_BEFORE : E_BEFORE + 9], geometry[k, R_BEFORE : R_BEFORE + 3] = E_b.ravel(), r_b
    geometry[:, AXIS : AXIS + 6] = model.axes
    return geometry


def pack_constants(model: TreeModel, kd: np.ndarray, friction_eps: float) -> np.ndarray:
    """Base acceleration, friction smoothing, rotor count, K_D and the rotor map in one array."""
    m = len(model.rotor_inertia)
    return np.concatenate([model.base_acceleration, [friction_eps, m], kd, np.ravel(model.rotor_map)])


# ---------------------------------------------------------------- small algebra on tuples


@njit(cache=True, inline="always")
def _matmul3(A, B):
    """3x3 product of row-major 9-tuples."""
    return (
        A[0] * B[0] + A[1] * B[3] + A[2] * B[6],
        A[0] * B[1] + A[1] * B[4] + A[2] * B[7],
        A[0] * B[2] + A[1] * B[5] + A[2] * B[8],
        A[3] * B[0] + A[4] * B[3] + A[5] * B[6],
        A[3] * B[1] + A[4] * B[4] + A[5] * B[7],
        A[3] * B[2] + A[4] * B[5] + A[5] * B[8],
        A[6] * B[0] + A[7] * B[3] + A[8] * B[6],
        A[6] * B[1] + A[7] * B[4] + A[8] * B[7],
        A[6] * B[2] + A[7] * B[5] + A[8] * B[8],
    )


@njit(cache=True, inline="always")
def _rotate(E, x, y, z):
    return E[0] * x + E[1] * y + E[2] * z, E[3] * x + E[4] * y + E[5] * z, E[6] * x + E[7] * y + E[8] * z


@njit(cache=True, inline="always")
def _rotate_back(E, x, y, z):
    """``E^T [x, y, z]``."""
    return E[0] * x + E[3] * y + E[6] * z, E[1] * x + E[4] * y + E[7] * z, E[2] * x + E[5] * y + E[8] * z


@njit(cache=True, inline="always")
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True, inline="always")
def _motion(E, r, v):
    """``X v`` for ``X = (E, r)``: ``[E w; E (u - r x w)]``."""
    c0, c1, c2 = _cross(r[0], r[1], r[2], v[0], v[1], v[2])
    a0, a1, a2 = _rotate(E, v[0], v[1], v[2])
    b0, b1, b2 = _rotate(E, v[3] - c0, v[4] - c1, v[5] - c2)
    return a0, a1, a2, b0, b1, b2


@njit(cache=True, inline="always")
def _force_back(E, r, f):
    """``X^T f`` (a child's force in its parent's frame): ``[E^T n + r x E^T f; E^T f]``."""
    g0, g1, g2 = _rotate_back(E, f[3], f[4], f[5])
    n0, n1, n2 = _rotate_back(E, f[0], f[1], f[2])
    c0, c1, c2 = _cross(r[0], r[1], r[2], g0, g1, g2)
    return n0 + c0, n1 + c1, n2 + c2, g0, g1, g2


@njit(cache=True, inline="always")
def _cross_motion(a, b):
    """``a x b`` for motion vectors (eq. 43)."""
    w0, w1, w2 = _cross(a[0], a[1], a[2], b[0], b[1], b[2])
    u0, u1, u2 = _cross(a[0], a[1], a[2], b[3], b[4], b[5])
    t0, t1, t2 = _cross(a[3], a[4], a[5], b[0], b[1], b[2])
    return w0, w1, w2, u0 + t0, u1 + t1, u2 + t2


@njit(cache=True, inline="always")
def _cross_force(v, f):
    """``v x* f``: ``[w x n + u x f; w x f]``."""
    n0, n1, n2 = _cross(v[0], v[1], v[2], f[0], f[1], f[2])
    t0, t1, t2 = _cross(v[3], v[4], v[5], f[3], f[4], f[5])
    g0, g1, g2 = _cross(v[0], v[1], v[2], f[3], f[4], f[5])
    return n0 + t0, n1 + t1, n2 + t2, g0, g1, g2


@njit(cache=True, inline="always")
def _inertia_times(a, v):
    """``I(a) v`` from the 10 parameters (eq. 11): ``[J w + p x u; m u - p x w]``."""
    w0, w1, w2, u0, u1, u2 = v
    h0, h1, h2 = _cross(a[6], a[7], a[8], u0, u1, u2)
    k0, k1, k2 = _cross(a[6], a[7], a[8], w0, w1, w2)
    return (
        a[0] * w0 + a[3] * w1 + a[4] * w2 + h0,
        a[3] * w0 + a[1] * w1 + a[5] * w2 + h1,
        a[4] * w0 + a[5] * w1 + a[2] * w2 + h2,
        a[9] * u0 - k0,
        a[9] * u1 - k1,
        a[9] * u2 - k2,
    )


@njit(cache=True, inline="always")
def _bilinear(x, y):
    """``[x^T R_i y]_i``, the 10 coefficients of ``x^T I(a) y`` (``spatial.inertia_bilinear``)."""
    c0, c1, c2 = _cross(y[3], y[4], y[5], x[0], x[1], x[2])
    d0, d1, d2 = _cross(x[3], x[4], x[5], y[0], y[1], y[2])
    return (
        x[0] * y[0],
        x[1] * y[1],
        x[2] * y[2],
        x[0] * y[1] + x[1] * y[0],
        x[0] * y[2] + x[2] * y[0],
        x[1] * y[2] + x[2] * y[1],
        c0 + d0,
        c1 + d1,
        c2 + d2,
        x[3] * y[3] + x[4] * y[4] + x[5] * y[5],
    )


@njit(cache=True, inline="always")
def _row6(A, k, c):
    return A[k, c], A[k, c + 1], A[k, c + 2], A[k, c + 3], A[k, c + 4], A[k, c + 5]


@njit(cache=True, inline="always")
def _row9(A, k, c):
    return (
        A[k, c],
        A[k, c + 1],
        A[k, c + 2],
        A[k, c + 3],
        A[k, c + 4],
        A[k, c + 5],
        A[k, c + 6],
        A[k, c + 7],
        A[k, c + 8],
    )


@njit(cache=True, inline="always")
def _put6(A, k, c, x):
    A[k, c], A[k, c + 1], A[k, c + 2], A[k, c + 3], A[k, c + 4], A[k, c + 5] = x


@njit(cache=True, inline="always")
def _body_transform(geometry, k, q):
    """``X = X_after X_J(q) X_before`` of body k as ``(E, r)``, composed in 3x3 form."""
    g = geometry
    E_a, E_b = _row9(g, k, E_AFTER), _row9(g, k, E_BEFORE)
    r_a = (g[k, R_AFTER], g[k, R_AFTER + 1], g[k, R_AFTER + 2])
    if g[k, TYPE] == 0.0:  # revolute about z: E_J = Rz(q)^T, r_J = 0
        c, s = np.cos(q), np.sin(q)
        E_j = (c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0)
        r_j = (0.0, 0.0, 0.0)
    else:  # prismatic along z
        E_j = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        r_j = (0.0, 0.0, q)
    E_jb = _matmul3(E_j, E_b)
    # X2 X1 = (E2 E1, r1 + E1^T r2): first X_J X_before, then X_after on top.
    t0, t1, t2 = _rotate_back(E_b, r_j[0], r_j[1], r_j[2])
    u0, u1, u2 = _rotate_back(E_jb, r_a[0], r_a[1], r_a[2])
    r = (g[k, R_BEFORE] + t0 + u0, g[k, R_BEFORE + 1] + t1 + u1, g[k, R_BEFORE + 2] + t2 + u2)
    return _matmul3(E_a, E_jb), r


# ---------------------------------------------------------------- the pass


@njit(cache=True)
def slotine_li_tick(geometry, constants, x, a, P, out, work):
    """One Table-1 pass: ``tau = Y a - K_D s`` and ``rate = -P Y^T s`` in O(n), written into ``out``.

    Parameters
    ----------
    geometry : (n, 32)
        :func:`pack_geometry`.
    constants : (8 + n + m n,)
        :func:`pack_constants`.
    x : (5, n)
        Rows ``q, qd, qd_r, qdd_r, s``.
    a, P : (p,)
        Parameters ``[links (n x 10) | rotors (m) | friction (n x 3)]`` and the diagonal gains.
    out : (n + p,)
        Written: ``[tau | rate]``.
    work : (n, 42)
        Scratch (transforms, ``v, w, wd, F, e``).
    """
    n = x.shape[1]
    m = int(constants[C_ROTORS])
    eps = constants[C_EPS]
    q, qd, qd_r, qdd_r, s = x[0], x[1], x[2], x[3], x[4]
    base = (
        constants[C_BASE],
        constants[C_BASE + 1],
        constants[C_BASE + 2],
        constants[C_BASE + 3],
        constants[C_BASE + 4],
        constants[C_BASE + 5],
    )
    for k in range(n):  # upward: eqs. 8-10 in body k's frame
        E, r = _body_transform(geometry, k, q[k])
        for i in range(9):
            work[k, W_E + i] = E[i]
        work[k, W_R], work[k, W_R + 1], work[k, W_R + 2] = r
        d = _row6(geometry, k, AXIS)
        p = int(geometry[k, PARENT])
        dqr = (d[0] * qd_r[k], d[1] * qd_r[k], d[2] * qd_r[k], d[3] * qd_r[k], d[4] * qd_r[k], d[5] * qd_r[k])
        if p >= 0:
            vp, wp, wdp = (
                _motion(E, r, _row6(work, p, W_V)),
                _motion(E, r, _row6(work, p, W_W)),
                _motion(E, r, _row6(work, p, W_WD)),
            )
            ep = _motion(E, r, _row6(work, p, W_S))
        else:
            vp, wp, wdp, ep = (0.0,) * 6, (0.0,) * 6, _motion(E, r, base), (0.0,) * 6
        v = (
            vp[0] + d[0] * qd[k],
            vp[1] + d[1] * qd[k],
            vp[2] + d[2] * qd[k],
            vp[3] + d[3] * qd[k],
            vp[4] + d[4] * qd[k],
            vp[5] + d[5] * qd[k],
        )
        c = _cross_motion(v, dqr)
        _put6(work, k, W_V, v)
        _put6(
            work,
            k,
            W_W,
            (wp[0] + dqr[0], wp[1] + dqr[1], wp[2] + dqr[2], wp[3] + dqr[3], wp[4] + dqr[4], wp[5] + dqr[5]),
        )
        _put6(
            work,
            k,
            W_WD,
            (
                wdp[0] + d[0] * qdd_r[k] + c[0],
                wdp[1] + d[1] * qdd_r[k] + c[1],
                wdp[2] + d[2] * qdd_r[k] + c[2],
                wdp[3] + d[3] * qdd_r[k] + c[3],
                wdp[4] + d[4] * qdd_r[k] + c[4],
                wdp[5] + d[5] * qdd_r[k] + c[5],
            ),
        )
        _put6(work, k, W_F, (0.0,) * 6)
        _put6(
            work,
            k,
            W_S,
            (
                ep[0] + d[0] * s[k],
                ep[1] + d[1] * s[k],
                ep[2] + d[2] * s[k],
                ep[3] + d[3] * s[k],
                ep[4] + d[4] * s[k],
                ep[5] + d[5] * s[k],
            ),
        )
    rate0 = n  # out = [tau | rate]
    for k in range(n - 1, -1, -1):  # downward: link forces, torques, adaptation
        ak = (
            a[10 * k],
            a[10 * k + 1],
            a[10 * k + 2],
            a[10 * k + 3],
            a[10 * k + 4],
            a[10 * k + 5],
            a[10 * k + 6],
            a[10 * k + 7],
            a[10 * k + 8],
            a[10 * k + 9],
        )
        v, w, wd = _row6(work, k, W_V), _row6(work, k, W_W), _row6(work, k, W_WD)
        wxv = _cross_motion(w, v)
        y = (
            wd[0] + 0.5 * wxv[0],
            wd[1] + 0.5 * wxv[1],
            wd[2] + 0.5 * wxv[2],
            wd[3] + 0.5 * wxv[3],
            wd[4] + 0.5 * wxv[4],
            wd[5] + 0.5 * wxv[5],
        )
        Iy, Iw, Iv = _inertia_times(ak, y), _inertia_times(ak, w), _inertia_times(ak, v)
        g1, g2 = _cross_force(v, Iw), _cross_force(w, Iv)
        F = _row6(work, k, W_F)
        F = (
            F[0] + Iy[0] + 0.5 * (g1[0] + g2[0]),
            F[1] + Iy[1] + 0.5 * (g1[1] + g2[1]),
            F[2] + Iy[2] + 0.5 * (g1[2] + g2[2]),
            F[3] + Iy[3] + 0.5 * (g1[3] + g2[3]),
            F[4] + Iy[4] + 0.5 * (g1[4] + g2[4]),
            F[5] + Iy[5] + 0.5 * (g1[5] + g2[5]),
        )
        d = _row6(geometry, k, AXIS)
        out[k] = d[0] * F[0] + d[1] * F[1] + d[2] * F[2] + d[3] * F[3] + d[4] * F[4] + d[5] * F[5]
        e = _row6(work, k, W_S)  # e = v - w, propagated from the s given (a dead zone shapes it)
        b1 = _bilinear(e, y)
        b2 = _bilinear(_cross_motion(v, e), w)
        b3 = _bilinear(_cross_motion(w, e), v)
        for i in range(10):
            j = 10 * k + i
            out[rate0 + j] = -P[j] * (b1[i] - 0.5 * (b2[i] + b3[i]))
        p = int(geometry[k, PARENT])
        if p >= 0:
            E = _row9(work, k, W_E)
            r = (work[k, W_R], work[k, W_R + 1], work[k, W_R + 2])
            Fp = _force_back(E, r, F)
            Fq = _row6(work, p, W_F)
            _put6(
                work, p, W_F, (Fq[0] + Fp[0], Fq[1] + Fp[1], Fq[2] + Fp[2], Fq[3] + Fp[3], Fq[4] + Fp[4], Fq[5] + Fp[5])
            )
    rotor0, kd0 = 10 * n, C_KD
    for i in range(m):  # rotors through the transmission
        row = C_KD + n + i * n
        acc, gs = 0.0, 0.0
        for k in range(n):
            acc += constants[row + k] * qdd_r[k]
            gs += constants[row + k] * s[k]
        for k in range(n):
            out[k] += a[rotor0 + i] * acc * constants[row + k]
        out[rate0 + rotor0 + i] = -P[rotor0 + i] * gs * acc
    friction0 = rotor0 + m
    for k in range(n):  # friction at the reference velocity, and -K_D s
        sign = np.tanh(qd_r[k] / eps) if eps > 0.0 else np.sign(qd_r[k]) * 1.0
        pos, neg = max(sign, 0.0), min(sign, 0.0)
        j = friction0 + 3 * k
        out[k] += a[j] * pos + a[j + 1] * neg + a[j + 2] * qd_r[k] - constants[kd0 + k] * s[k]
        out[rate0 + j] = -P[j] * s[k] * pos
        out[rate0 + j + 1] = -P[j + 1] * s[k] * neg
        out[rate0 + j + 2] = -P[j + 2] * s[k] * qd_r[k]


class CompiledSlotineLi:
    """:class:`~controllers.dynamics.slotine_li.SlotineLi` on the compiled pass, with its packed arrays.

    Parameters
    ----------
    model
        The tree (geometry only is used).
    kd
        Diagonal of K_D (zero when the P.D. term is applied elsewhere).
    friction_eps
        Smoothing velocity of sgn(qd_r) (rad/s); 0 for the exact sign.
    """

    def __init__(self, model: TreeModel, kd: np.ndarray | None = None, friction_eps: float = 0.0):
        n = model.n
        self.model = model
        self.layout = ParameterLayout(n, len(model.rotor_inertia))
        kd = np.zeros(n) if kd is None else np.asarray(kd, dtype=float)
        if kd.shape != (n,):
            raise ValueError(f"kd must have {n} entries, got shape {kd.shape}")
        self.kd, self.friction_eps = kd, float(friction_eps)
        self.geometry = pack_geometry(model)
        self.constants = pack_constants(model, kd, float(friction_eps))
        self.x = np.zeros((5, n))  # q, qd, qd_r, qdd_r, s: write here and call step()
        self.out = np.zeros(n + self.layout.size)
        self.work = np.zeros((n, WORKSPACE_COLUMNS))
        self.tau, self.rate = self.out[:n], self.out[n:]
        # Compile, or load from numba's cache, now rather than inside the first control tick.
        self.step(np.zeros(self.layout.size), np.zeros(self.layout.size))

    def step(self, a_hat: np.ndarray, P: np.ndarray) -> None:
        """The pass on the state already in ``self.x``; results in ``self.tau`` and ``self.rate``."""
        slotine_li_tick(self.geometry, self.constants, self.x, a_hat, P, self.out, self.work)

    def tick(self, q, qd, qd_r, qdd_r, s, a_hat, P) -> tuple[np.ndarray, np.ndarray]:
        """Torque ``Y a_hat - K_D s`` and adaptation rate ``-P Y^T s`` (views, overwritten next call)."""
        x = self.x
        x[0], x[1], x[2], x[3], x[4] = q, qd, qd_r, qdd_r, s
        slotine_li_tick(
            self.geometry,
            self.constants,
            x,
            np.asarray(a_hat, dtype=float),
            np.asarray(P, dtype=float),
            self.out,
            self.work,
        )
        return self.tau, self.rate
