"""Rotation math for the core: quaternions, matrices and Euler angles, vectorized with numpy.

Conventions:

* Quaternions are ``(w, x, y, z)`` arrays with the components on the last axis, unit length,
  acting on column vectors (``v' = q v q*``). Any leading shape broadcasts: ``(F, J, 4)``.
* Rotation matrices act on column vectors; their columns are the rotated basis axes.
* An Euler *order* is a string of axes in the order they are **applied** (Blender's
  ``rotation_mode`` meaning): ``'XYZ'`` is the matrix ``Rz @ Ry @ Rx``. A BVH ``CHANNELS`` line
  lists axes the other way round (``Zrotation Xrotation Yrotation`` is ``Rz @ Rx @ Ry``, i.e.
  the applied order ``'YXZ'``); :func:`bvh_channel_order_to_applied` converts.
* Angles are radians unless a name says ``deg``.

The Euler extraction follows Shoemake's "Euler angle conversion" (Graphics Gems IV) generalised
to the six Tait-Bryan orders; continuity helpers follow Blender's ``make_compatible``.
"""
from __future__ import annotations

import numpy as np

__all__ = [
    "qmul", "qconj", "qinv", "qnormalize", "qrot", "qidentity", "qfrom_axis_angle",
    "qbetween", "qto_matrix", "qfrom_matrix", "qfrom_euler", "qto_euler", "matrix_from_euler",
    "matrix_to_euler", "qcontinuous", "unwrap_euler", "qangle", "bvh_channel_order_to_applied",
    "qslerp", "axis_quat", "qmul_axis", "qaxis", "vdot", "vnorm", "rowsum", "unwrap_frames",
    "wrap_angle", "cos_sin",
]

_AXIS = {"X": 0, "Y": 1, "Z": 2}


def _dense(a) -> np.ndarray:
    """``a`` as a float array whose elements are contiguous: a strided view (e.g. one joint of an
    (F, J, 4) array) is copied once, since the component-wise formulas below read every component
    several times and strided reads cost far more than one copy. Broadcast views stay views."""
    a = np.asarray(a, float)
    if a.flags.c_contiguous or 0 in a.strides:
        return a
    return np.ascontiguousarray(a)


def vdot(a: np.ndarray, b: np.ndarray, keepdims: bool = False) -> np.ndarray:
    """``vdot(a, b)`` for short vectors (..., 3 or 4), as explicit component products
    (the same left-to-right sum, without numpy's slow reduction over a tiny last axis)."""
    a = _dense(a)
    b = _dense(b)
    n = max(a.shape[-1], b.shape[-1])
    if n > 4:
        return np.sum(a * b, axis=-1, keepdims=keepdims)
    s = a[..., 0] * b[..., 0]
    for k in range(1, n):
        s = s + a[..., k] * b[..., k]
    return s[..., None] if keepdims else s


def rowsum(x: np.ndarray) -> np.ndarray:
    """``x.sum(-1)`` for a short last axis (<= 4), as the same left-to-right additions."""
    x = np.asarray(x)
    n = x.shape[-1]
    if n > 4 or n == 0:
        return x.sum(-1)
    s = x[..., 0]
    for k in range(1, n):
        s = s + x[..., k]
    return s if n > 1 else s.copy()


def vnorm(v: np.ndarray, keepdims: bool = False) -> np.ndarray:
    """``vnorm(v)`` for short vectors (..., 3 or 4); same values."""
    v = _dense(v)
    if v.shape[-1] > 4:
        return np.linalg.norm(v, axis=-1, keepdims=keepdims)
    s = v[..., 0] * v[..., 0]
    for k in range(1, v.shape[-1]):
        s = s + v[..., k] * v[..., k]
    s = np.sqrt(s)
    return s[..., None] if keepdims else s


def qidentity(shape=()) -> np.ndarray:
    """Identity quaternions of leading shape ``shape``."""
    q = np.zeros(tuple(shape) + (4,))
    q[..., 0] = 1.0
    return q


def qnormalize(q: np.ndarray) -> np.ndarray:
    """``q`` scaled to unit length."""
    q = _dense(q)
    n = vnorm(q, keepdims=True)
    return q / np.where(n < 1e-12, 1.0, n)


def qconj(q: np.ndarray) -> np.ndarray:
    """Conjugate ``(w, -x, -y, -z)``: the inverse of a unit quaternion."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


qinv = qconj  # unit quaternions only


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    a = _dense(a)
    b = _dense(b)
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    for k, comp in enumerate(_qmul((aw, ax, ay, az), (bw, bx, by, bz))):  # the same sums
        out[..., k] = comp
    return out


def cos_sin(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(np.cos(x), np.sin(x))``, the same values, without the (slow, scalar) trigonometry on
    rows (along the first axis) that are all zeros, e.g. a locked axis's angles or an unused
    channel: cos(+-0) is 1 and sin(+-0) is +-0 exactly."""
    x = np.asarray(x, float)
    if x.ndim == 0 or not x.size:
        return np.cos(x), np.sin(x)
    moving = x.reshape(x.shape[0], -1).any(axis=1) if x.ndim > 1 else np.array([x.any()])
    if moving.all():
        return np.cos(x), np.sin(x)
    c, s = np.ones_like(x), x.copy()
    if x.ndim == 1:
        return c, s
    rows = np.flatnonzero(moving)
    if len(rows):
        c[rows] = np.cos(x[rows])
        s[rows] = np.sin(x[rows])
    return c, s


_cos_sin = cos_sin  # for the functions whose cos_sin argument hides the name


def qmul_axis(q: np.ndarray, axis: str, angle: np.ndarray, *, left: bool = False) -> np.ndarray:
    """``q * axis_quat(axis, angle)`` (or ``axis_quat(axis, angle) * q`` with ``left``) without
    building the sparse axis quaternion: 8 products instead of 16."""
    q = _dense(q)
    half = 0.5 * np.asarray(angle, float)
    c, s = cos_sin(half)
    out = np.empty(np.broadcast_shapes(q.shape, c.shape + (4,)))
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    k = _AXIS[axis]
    # sign of the cross-product terms: q * e_k has +s for the cyclic successor, the reverse for left
    i1, i2 = 1 + (k + 1) % 3, 1 + (k + 2) % 3
    v = (x, y, z)
    qk, q1, q2 = v[k], v[(k + 1) % 3], v[(k + 2) % 3]
    out[..., 0] = w * c - qk * s
    out[..., 1 + k] = qk * c + w * s
    if left:
        out[..., i1] = q1 * c - q2 * s
        out[..., i2] = q2 * c + q1 * s
    else:
        out[..., i1] = q1 * c + q2 * s
        out[..., i2] = q2 * c - q1 * s
    return out


def qaxis(q: np.ndarray, k: int) -> np.ndarray:
    """``qrot(q, e_k)``: the k-th basis axis rotated by unit ``q`` (a rotation-matrix column)."""
    q = _dense(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3,))
    if k == 0:
        out[..., 0] = 1 - 2 * (y * y + z * z)
        out[..., 1] = 2 * (x * y + w * z)
        out[..., 2] = 2 * (x * z - w * y)
    elif k == 1:
        out[..., 0] = 2 * (x * y - w * z)
        out[..., 1] = 1 - 2 * (x * x + z * z)
        out[..., 2] = 2 * (y * z + w * x)
    else:
        out[..., 0] = 2 * (x * z + w * y)
        out[..., 1] = 2 * (y * z - w * x)
        out[..., 2] = 1 - 2 * (x * x + y * y)
    return out


def qrot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4)."""
    q = _dense(q)
    v = _dense(v)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * cross(u, v)
    return v + w * t + cross(u, t)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` for (..., 3) arrays without its generic overhead."""
    a, b = _dense(a), _dense(b)
    out = np.empty(np.broadcast_shapes(np.shape(a), np.shape(b)))
    for k, comp in enumerate(_cross((a[..., 0], a[..., 1], a[..., 2]), (b[..., 0], b[..., 1], b[..., 2]))):
        out[..., k] = comp  # the same products and differences
    return out


def qfrom_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternion rotating by ``angle`` (radians) about unit ``axis``."""
    axis = np.asarray(axis, float)
    n = vnorm(axis, keepdims=True)
    axis = axis / np.where(n < 1e-12, 1.0, n)
    half = 0.5 * np.asarray(angle, float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis], axis=-1)


def axis_quat(axis: str, angle: np.ndarray) -> np.ndarray:
    """Quaternion of a rotation by ``angle`` about the basis axis ``'X'``, ``'Y'`` or ``'Z'``."""
    angle = np.asarray(angle, float)
    q = np.zeros(angle.shape + (4,))
    q[..., 0], q[..., 1 + _AXIS[axis]] = cos_sin(0.5 * angle)
    return q


def qbetween(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Shortest-arc rotation taking direction ``u`` onto direction ``v`` (any lengths)."""
    u = np.asarray(u, float)
    v = np.asarray(v, float)
    u, v = np.broadcast_arrays(u, v)
    un = u / np.maximum(vnorm(u, keepdims=True), 1e-12)
    vn = v / np.maximum(vnorm(v, keepdims=True), 1e-12)
    d = vdot(un, vn, keepdims=True)
    c = cross(un, vn)
    q = np.concatenate([1.0 + d, c], axis=-1)
    # Opposite vectors: rotate by pi about any axis perpendicular to u.
    opposite = (1.0 + d[..., 0]) < 1e-9
    if np.any(opposite):
        uo = un[opposite]
        alt = np.where(np.abs(uo[:, :1]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
        perp = cross(uo, alt)
        perp /= vnorm(perp, keepdims=True)
        q[opposite] = np.concatenate([np.zeros((len(uo), 1)), perp], axis=-1)
    return qnormalize(q)


def qangle(q: np.ndarray) -> np.ndarray:
    """Rotation angle of each quaternion, in [0, pi]."""
    return 2.0 * np.arccos(np.clip(np.abs(q[..., 0]), 0.0, 1.0))


def qto_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions."""
    q = qnormalize(np.asarray(q, float))
    w, x, y, z = np.moveaxis(q, -1, 0)
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - w * z)
    m[..., 0, 2] = 2 * (x * z + w * y)
    m[..., 1, 0] = 2 * (x * y + w * z)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - w * x)
    m[..., 2, 0] = 2 * (x * z - w * y)
    m[..., 2, 1] = 2 * (y * z + w * x)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def qfrom_matrix(m: np.ndarray) -> np.ndarray:
    """Quaternion (w >= 0) of rotation matrices (..., 3, 3); robust branch per element."""
    m = np.asarray(m, float)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    q = np.empty((m.shape[0], 4))
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    diag = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    best = np.where(tr > diag.max(axis=1), 3, diag.argmax(axis=1))
    for case in range(4):
        s = best == case
        if not np.any(s):
            continue
        a = m[s]
        if case == 3:
            r = np.sqrt(np.maximum(1.0 + tr[s], 1e-12)) * 2
            q[s] = np.stack([0.25 * r, (a[:, 2, 1] - a[:, 1, 2]) / r,
                             (a[:, 0, 2] - a[:, 2, 0]) / r, (a[:, 1, 0] - a[:, 0, 1]) / r], axis=1)
        else:
            i = case
            j, k = (i + 1) % 3, (i + 2) % 3
            r = np.sqrt(np.maximum(1.0 + a[:, i, i] - a[:, j, j] - a[:, k, k], 1e-12)) * 2
            out = np.empty((len(a), 4))
            out[:, 0] = (a[:, k, j] - a[:, j, k]) / r
            out[:, 1 + i] = 0.25 * r
            out[:, 1 + j] = (a[:, j, i] + a[:, i, j]) / r
            out[:, 1 + k] = (a[:, k, i] + a[:, i, k]) / r
            q[s] = out
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return qnormalize(q).reshape(shape + (4,))


def qfrom_euler(angles: np.ndarray, order: str) -> np.ndarray:
    """Quaternion of Euler ``angles`` (..., len(order)) applied in ``order`` (first axis first).

    ``order`` may have fewer than three axes (a locked joint, e.g. ``'X'`` or ``'YX'``).
    """
    angles = np.asarray(angles, float)
    if not order:
        return qidentity(angles.shape[:-1])
    q = axis_quat(order[0], angles[..., 0])
    for i in range(1, len(order)):
        q = qmul_axis(q, order[i], angles[..., i], left=True)
    return q


def qfrom_euler_components(angles: np.ndarray, order: str) -> tuple:
    """:func:`qfrom_euler` as its four component arrays (w, x, y, z), the same operations."""
    angles = np.asarray(angles, float)
    shape = angles.shape[:-1]
    if not order:
        return (np.ones(shape), np.zeros(shape), np.zeros(shape), np.zeros(shape))
    c, s = cos_sin(0.5 * angles[..., 0])
    zero = np.zeros(shape)
    q = [c, zero, zero, zero]  # axis_quat; the products below never write into their inputs
    q[1 + _AXIS[order[0]]] = s
    for i in range(1, len(order)):
        c, s = cos_sin(0.5 * angles[..., i])
        k = _AXIS[order[i]]
        w, v = q[0], q[1:]
        qk, q1, q2 = v[k], v[(k + 1) % 3], v[(k + 2) % 3]
        # qmul_axis(left=True): axis_quat(axis, angle) * q
        nq = [None] * 4
        nq[0] = w * c - qk * s
        nq[1 + k] = qk * c + w * s
        nq[1 + (k + 1) % 3] = q1 * c - q2 * s
        nq[1 + (k + 2) % 3] = q2 * c + q1 * s
        q = nq
    return tuple(q)


def matrix_from_euler(angles: np.ndarray, order: str) -> np.ndarray:
    """Rotation matrices of Euler angles applied in ``order``."""
    return qto_matrix(qfrom_euler(angles, order))


def matrix_to_euler(m: np.ndarray, order: str) -> np.ndarray:
    """Euler angles (..., 3) in applied ``order`` (a permutation of 'XYZ') of matrices ``m``.

    For ``R = Rk(c) Rj(b) Ri(a)`` with applied order ``i, j, k``, returns ``(a, b, c)``.
    """
    m = np.asarray(m, float)
    i, j, k = (_AXIS[a] for a in order)
    # parity +1 when (i, j, k) is a cyclic permutation of (0, 1, 2)
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    # R = Rk Rj Ri ; element R[k, i] = -sign * sin(b)
    sb = np.clip(-sign * m[..., k, i], -1.0, 1.0)
    b = np.arcsin(sb)
    cb = np.sqrt(np.maximum(0.0, 1.0 - sb * sb))
    gimbal = cb < 1e-7
    a = np.arctan2(sign * m[..., k, j], m[..., k, k])
    c = np.arctan2(sign * m[..., j, i], m[..., i, i])
    if np.any(gimbal):
        # Only a + c (or a - c) is defined: put it all on the first axis.
        a_g = np.arctan2(-sign * m[..., j, k], m[..., j, j])
        a = np.where(gimbal, a_g, a)
        c = np.where(gimbal, 0.0, c)
    return np.stack([a, b, c], axis=-1)


def _qmatrix_entry(w, x, y, z, r: int, c: int) -> np.ndarray:
    """Entry (r, c) of the rotation matrix of normalised (w, x, y, z), as in :func:`qto_matrix`."""
    v = (x, y, z)
    if r == c:
        a, b = v[(r + 1) % 3], v[(r + 2) % 3]
        s, t = a * a, b * b
        if _same_arrays(s, t):  # the same operations, in place
            s += t
            s *= 2
            return np.subtract(1, s, out=s)
        return 1 - 2 * (a * a + b * b)
    k = 3 - r - c  # the third axis
    pair = v[r] * v[c] if r < c else v[c] * v[r]
    # m[r, c] = 2 (v_r v_c -+ w v_k): minus when (r, c) is a cyclic pair (0,1), (1,2), (2,0)
    wv = w * v[k]
    if _same_arrays(pair, wv):
        if (c - r) % 3 == 1:
            pair -= wv
        else:
            pair += wv
        pair *= 2
        return pair
    return 2 * (pair - w * v[k]) if (c - r) % 3 == 1 else 2 * (pair + w * v[k])


def qto_euler(q: np.ndarray, order: str) -> np.ndarray:
    """Same as ``matrix_to_euler(qto_matrix(q), order)``, computing only the matrix entries
    the decomposition reads."""
    q = qnormalize(np.asarray(q, float))
    a, b, c = euler_from_components(q[..., 0], q[..., 1], q[..., 2], q[..., 3], order)
    out = np.empty(q.shape[:-1] + (3,))
    out[..., 0] = a
    out[..., 1] = b
    out[..., 2] = c
    return out


def euler_from_components(w, x, y, z, order: str):
    """(a, b, c) Euler angles in applied ``order`` of the normalised quaternion given as its four
    component arrays (the core of :func:`qto_euler`)."""
    i, j, k = (_AXIS[a] for a in order)
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    sb = _qmatrix_entry(w, x, y, z, k, i)
    if type(sb) is np.ndarray:  # the same operations, in place on the fresh matrix entries
        sb *= -sign
        np.clip(sb, -1.0, 1.0, out=sb)
        b = np.arcsin(sb)
        cb = sb * sb
        np.subtract(1.0, cb, out=cb)
        np.maximum(0.0, cb, out=cb)
        np.sqrt(cb, out=cb)
        m_kj = _qmatrix_entry(w, x, y, z, k, j)
        m_kj *= sign
        a = np.arctan2(m_kj, _qmatrix_entry(w, x, y, z, k, k))
        m_ji = _qmatrix_entry(w, x, y, z, j, i)
        m_ji *= sign
        c = np.arctan2(m_ji, _qmatrix_entry(w, x, y, z, i, i))
    else:
        sb = np.clip(-sign * sb, -1.0, 1.0)
        b = np.arcsin(sb)
        cb = np.sqrt(np.maximum(0.0, 1.0 - sb * sb))
        a = np.arctan2(sign * _qmatrix_entry(w, x, y, z, k, j), _qmatrix_entry(w, x, y, z, k, k))
        c = np.arctan2(sign * _qmatrix_entry(w, x, y, z, j, i), _qmatrix_entry(w, x, y, z, i, i))
    gimbal = cb < 1e-7
    if np.any(gimbal):
        a_g = np.arctan2(-sign * _qmatrix_entry(w, x, y, z, j, k), _qmatrix_entry(w, x, y, z, j, j))
        a = np.where(gimbal, a_g, a)
        c = np.where(gimbal, 0.0, c)
    return a, b, c


def qcontinuous(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Flip quaternion signs along ``axis`` (frames) so neighbours lie in one hemisphere."""
    q = np.moveaxis(np.asarray(q, float), axis, 0)  # read only: the result is a new array
    if len(q) < 2:
        return np.moveaxis(q.copy(), 0, axis)
    dots = vdot(q[1:], q[:-1])
    flips = np.cumsum(dots < 0, axis=0) % 2
    sign = np.concatenate([np.ones((1,) + flips.shape[1:]), 1.0 - 2.0 * flips], axis=0)
    return np.moveaxis(q * sign[..., None], 0, axis)


def unwrap_euler(e: np.ndarray, order: str = "XYZ", axis: int = 0, *, alternatives: bool = True) -> np.ndarray:
    """Make Euler sequences continuous along ``axis`` (frames).

    With ``alternatives`` (three free axes), a frame switches to the equivalent triple
    ``(a+pi, pi-b, c+pi)`` whenever the raw extraction jumped branch since the previous frame
    (the branch state is a running parity, so this is vectorized); then 2*pi jumps are unwrapped.
    ``e`` has the three angles on the last axis, in applied ``order``.
    """
    e = np.moveaxis(np.asarray(e, float), axis, 0)  # read only: the result is a new array
    if len(e) < 2:
        return np.moveaxis(e.copy(), 0, axis)

    def wrap(x):
        return (x + np.pi) % (2 * np.pi) - np.pi

    if alternatives:
        alt = np.stack([e[..., 0] + np.pi, np.pi - e[..., 1], e[..., 2] + np.pi], axis=-1)
        d_same = rowsum(np.abs(wrap(e[1:] - e[:-1])))
        d_flip = rowsum(np.abs(wrap_angle(alt[1:] - e[:-1])))  # = wrap(), faster on these
        flipped = d_flip + 1e-6 < d_same
        state = np.concatenate([np.zeros((1,) + flipped.shape[1:], bool),
                                np.cumsum(flipped, axis=0) % 2 == 1], axis=0)
        e = np.where(state[..., None], alt, e)
    out = unwrap_frames(e)
    return np.moveaxis(out, 0, axis)


def unwrap_frames(p: np.ndarray) -> np.ndarray:
    """``np.unwrap(p, axis=0)``, the same values: a column (along axis 0) without a step of pi or
    more gets no correction, so only the columns with one (or a nan) go through numpy's unwrap;
    the others are ``p`` plus the zero correction (as numpy adds it, turning -0.0 into 0.0)."""
    p = np.asarray(p, float)
    if p.shape[0] < 2:
        return np.unwrap(p, axis=0)
    flat = p.reshape(p.shape[0], -1)
    jumps = np.flatnonzero(~(np.abs(np.diff(flat, axis=0)) < np.pi).all(axis=0))
    out = np.empty_like(flat)
    out[0] = flat[0]
    np.add(flat[1:], 0.0, out=out[1:])
    if len(jumps):
        out[:, jumps] = np.unwrap(flat[:, jumps], axis=0)
    return out.reshape(p.shape)


_TWO_PI = 2 * np.pi


def wrap_angle(x: np.ndarray) -> np.ndarray:
    """``(x + pi) % (2 pi) - pi``, the same values (signed zeros too). For x in [-3 pi, 3 pi)
    numpy's float remainder is fmod (exact) plus one correction: ``x + pi`` itself on [0, 2 pi),
    plus 2 pi below it, minus 2 pi (exact there) above; computed directly, that is about twice
    as fast as fmod when many values need the correction (angle alternatives such as a + pi).
    Anything else (nan, inf, far angles) takes the remainder."""
    v = x + np.pi
    if type(v) is not np.ndarray or not v.size or not (v.min() >= -_TWO_PI and v.max() < 2 * _TWO_PI):
        return v % _TWO_PI - np.pi
    r = np.where(v < 0, v + _TWO_PI, np.where(v >= _TWO_PI, v - _TWO_PI, v))
    r -= np.pi
    return r


def qslerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Normalised linear blend (nlerp) of quaternions; good enough for the small blends we do."""
    t = np.asarray(t, float)[..., None]
    b = np.where(vdot(a, b, keepdims=True) < 0, -b, b)
    return qnormalize((1.0 - t) * a + t * b)


def bvh_channel_order_to_applied(channel_axes: str) -> str:
    """BVH lists rotation channels outermost first (``ZXY`` = ``Rz Rx Ry``); the applied order
    (innermost first, Blender ``rotation_mode`` meaning) is the reverse (``'YXZ'``)."""
    return channel_axes[::-1]


# ----------------------------------------------------------------------- component-major math
# Each mirrors the function of the same name above operation for operation (so the values are
# identical), on tuples of contiguous component arrays (w, x, y, z) / (x, y, z): component-major
# data avoids the strided access of (..., 4) arrays. Used by the IK and the source FK.
def _same_arrays(*xs) -> bool:
    """All ndarrays of one shape: the in-place variants below may then reuse them."""
    first = xs[0]
    if type(first) is not np.ndarray:
        return False
    shape = first.shape
    return all(type(x) is np.ndarray and x.shape == shape for x in xs[1:])


def _comps(a: np.ndarray) -> tuple:
    return tuple(np.ascontiguousarray(a[..., k]) for k in range(a.shape[-1]))


def _vsub(a, b):
    return tuple(x - y for x, y in zip(a, b, strict=True))


def _vadd(a, b):
    return tuple(x + y for x, y in zip(a, b, strict=True))


def _vadd_scaled(a, s, b):
    return tuple(x + s * y for x, y in zip(a, b, strict=True))


def _vdot(a, b):
    out = a[0] * b[0]
    if len(a) > 1:
        t = a[1] * b[1]
        if type(out) is np.ndarray and type(t) is np.ndarray and out.shape == t.shape:
            # the same left-to-right sum, in place (fewer temporaries: this runs in every loop)
            out += t
            for k in range(2, len(a)):
                np.multiply(a[k], b[k], out=t)
                out += t
            return out
        out = out + t
        for k in range(2, len(a)):
            out = out + a[k] * b[k]
    return out


def _vnorm(a):
    s = _vdot(a, a)
    return np.sqrt(s, out=s) if type(s) is np.ndarray else np.sqrt(s)


def _cross(a, b):
    a0, a1, a2 = a
    b0, b1, b2 = b
    x, t = a1 * b2, a2 * b1
    if type(x) is np.ndarray and type(t) is np.ndarray and x.shape == t.shape:
        try:  # the same products and differences, in place
            x -= t
            y = a2 * b0
            np.multiply(a0, b2, out=t)
            y -= t
            z = a0 * b1
            np.multiply(a1, b0, out=t)
            z -= t
            return (x, y, z)
        except ValueError:  # components that broadcast to more than x's shape
            pass
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    w, t = aw * bw, ax * bx
    if type(w) is np.ndarray and type(t) is np.ndarray and w.shape == t.shape:
        try:  # the same products and left-to-right sums, in place
            w -= t
            np.multiply(ay, by, out=t)
            w -= t
            np.multiply(az, bz, out=t)
            w -= t
            x = aw * bx
            np.multiply(ax, bw, out=t)
            x += t
            np.multiply(ay, bz, out=t)
            x += t
            np.multiply(az, by, out=t)
            x -= t
            y = aw * by
            np.multiply(ax, bz, out=t)
            y -= t
            np.multiply(ay, bw, out=t)
            y += t
            np.multiply(az, bx, out=t)
            y += t
            z = aw * bz
            np.multiply(ax, by, out=t)
            z += t
            np.multiply(ay, bx, out=t)
            z -= t
            np.multiply(az, bw, out=t)
            z += t
            return (w, x, y, z)
        except ValueError:  # components that broadcast to more than w's shape
            pass
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def _qmul_axis_x(q, angle, cos_sin=None):
    """``q * axis_quat('X', angle)`` (rotations.qmul_axis); ``cos_sin``: the cosine and sine of
    ``angle / 2`` when the caller has them."""
    if cos_sin is None:
        c, s = _cos_sin(0.5 * np.asarray(angle, float))
    else:
        c, s = cos_sin
    w, x, y, z = q
    r0, t = w * c, x * s
    if _same_arrays(r0, t):
        try:  # the same products and sums, in place
            r0 -= t
            r1 = x * c
            np.multiply(w, s, out=t)
            r1 += t
            r2 = y * c
            np.multiply(z, s, out=t)
            r2 += t
            r3 = z * c
            np.multiply(y, s, out=t)
            r3 -= t
            return (r0, r1, r2, r3)
        except ValueError:
            pass
    return (w * c - x * s, x * c + w * s, y * c + z * s, z * c - y * s)


def _qaxis(q, k: int):
    w, x, y, z = q
    if k == 0:
        return (1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y))
    if k == 1:
        return (2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x))
    return (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))


def _qnormalize(q):
    n = _vnorm(q)
    d = np.where(n < 1e-12, 1.0, n)
    return tuple(c / d for c in q)


def _unit(v):
    """``v / max(|v|, 1e-12)``, as qbetween normalises its arguments."""
    n = _vnorm(v)
    n = np.maximum(n, 1e-12, out=n) if type(n) is np.ndarray else np.maximum(n, 1e-12)
    return tuple(c / n for c in v)


def _qbetween(u, v, v_unit=None):
    """qbetween on components; ``v_unit``: ``_unit(v)`` when the caller already has it."""
    un = _unit(u)
    vn = v_unit if v_unit is not None else _unit(v)
    d = _vdot(un, vn)
    c = _cross(un, vn)
    q = [1.0 + d, c[0], c[1], c[2]]
    opposite = q[0] < 1e-9  # (1.0 + d) < 1e-9
    if np.any(opposite):
        uo = np.stack([c_[opposite] for c_ in un], axis=-1)
        alt = np.where(np.abs(uo[:, :1]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
        perp = cross(uo, alt)
        perp /= vnorm(perp, keepdims=True)
        q = [x.copy() for x in q]
        q[0][opposite] = 0.0
        for k in range(3):
            q[1 + k][opposite] = perp[:, k]
    return _qnormalize(tuple(q))


def _qrot(q, v):
    """rotations.qrot on components; ``v`` may hold scalars (a constant vector)."""
    w, u = q[0], q[1:]
    t = tuple(2.0 * c for c in _cross(u, v))
    ut = _cross(u, t)
    if _same_arrays(*t, *ut) and (type(w) is not np.ndarray or w.shape == t[0].shape):
        try:  # the same sums in place: (v + w t) + u x t, t no longer needed
            for tk, vk, utk in zip(t, v, ut, strict=True):
                tk *= w
                tk += vk
                tk += utk
            return t
        except ValueError:
            pass
    return tuple(v[k] + w * t[k] + ut[k] for k in range(3))


def _qrot_y(q, length):
    """``_qrot(q, (0, length, 0))`` with the products by the zero components left out (each was
    an exact +-0 that leaves the sums unchanged): the same values, half the operations."""
    w, x, y, z = q
    t0 = 2.0 * -(z * length)
    t2 = 2.0 * (x * length)
    r0, tmp = w * t0, y * t2
    if _same_arrays(r0, tmp, t0, t2):
        try:  # the same products and sums, in place
            r0 += tmp
            r1 = z * t0
            np.multiply(x, t2, out=tmp)
            r1 -= tmp
            r1 += length
            r2 = w * t2
            np.multiply(y, t0, out=tmp)
            r2 -= tmp
            return (r0, r1, r2)
        except ValueError:
            pass
    return (w * t0 + y * t2, length + (z * t0 - x * t2), w * t2 - y * t0)


def _qrot_x(q):
    """``_qrot(q, (1, 0, 0))`` likewise (see :func:`_qrot_y`)."""
    w, x, y, z = q
    t1 = 2.0 * z
    t2 = 2.0 * -y
    r0, tmp = y * t2, z * t1
    if _same_arrays(r0, tmp, t1, t2):
        try:  # the same products and sums, in place
            r0 -= tmp
            r0 += 1.0
            r1 = w * t1
            np.multiply(x, t2, out=tmp)
            r1 -= tmp
            r2 = w * t2
            np.multiply(x, t1, out=tmp)
            r2 += tmp
            return (r0, r1, r2)
        except ValueError:
            pass
    return (1.0 + (y * t2 - z * t1), w * t1 - x * t2, w * t2 + x * t1)
