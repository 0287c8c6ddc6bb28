"""Rotations: 1-2-3 Euler angles, their partials, quaternions and rotation vectors.

Conventions (the paper's): a transformation matrix ``A`` maps spin-frame components to
body components, ``{V}_1 = [A]{V}_s`` (eq 9). Quaternions ``(w, x, y, z)`` describe the
active rotation ``C = A^T`` that carries spin-frame axes onto body axes.
"""

import math

import numpy as np


def skew(v):
    """Skew-symmetric matrix ``ṽ`` with ``ṽ u = v × u``; v shape (3,)."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]], dtype=np.result_type(v, float))


def euler123(phi):
    """Transformation A(φ) for a (1,2,3) rotation sequence, A = A3(φ3) A2(φ2) A1(φ1) (eq 9).

    Works for complex φ (complex-step derivatives).
    """
    c1, c2, c3 = np.cos(phi)
    s1, s2, s3 = np.sin(phi)
    return np.array([
        [c2 * c3, c1 * s3 + s1 * s2 * c3, s1 * s3 - c1 * s2 * c3],
        [-c2 * s3, c1 * c3 - s1 * s2 * s3, s1 * c3 + c1 * s2 * s3],
        [s2, -s1 * c2, c1 * c2],
    ])


def euler123_partials(phi):
    """P[i, j, k] = ∂A_ij/∂φ_k for the (1,2,3) sequence (eq 42); shape (3, 3, 3)."""
    c1, c2, c3 = np.cos(phi)
    s1, s2, s3 = np.sin(phi)
    P = np.empty((3, 3, 3), dtype=np.result_type(phi, float))
    P[:, :, 0] = [[0.0, -s1 * s3 + c1 * s2 * c3, c1 * s3 + s1 * s2 * c3],
                  [0.0, -s1 * c3 - c1 * s2 * s3, c1 * c3 - s1 * s2 * s3],
                  [0.0, -c1 * c2, -s1 * c2]]
    P[:, :, 1] = [[-s2 * c3, s1 * c2 * c3, -c1 * c2 * c3],
                  [s2 * s3, -s1 * c2 * s3, c1 * c2 * s3],
                  [c2, s1 * s2, -c1 * s2]]
    P[:, :, 2] = [[-c2 * s3, c1 * c3 - s1 * s2 * s3, s1 * c3 + c1 * s2 * s3],
                  [-c2 * c3, -c1 * s3 - s1 * s2 * c3, -s1 * s3 + c1 * s2 * c3],
                  [0.0, 0.0, 0.0]]
    return P


def S_matrix(phi):
    """S(φ) of eq 69: body angular velocity relative to the spin frame is ω' = S φ̇."""
    c2, c3 = np.cos(phi[1]), np.cos(phi[2])
    s2, s3 = np.sin(phi[1]), np.sin(phi[2])
    return np.array([[c3 * c2, s3, 0.0], [-s3 * c2, c3, 0.0], [s2, 0.0, 1.0]])


def quat_to_A(q):
    """Transformation A (spin -> body) of quaternion q = (w, x, y, z); q need not be unit.

    Dividing by |q|² makes A exactly orthogonal whatever the integrator's drift of |q|.
    q of shape (4,) gives (3, 3); (n, 4) gives (n, 3, 3).
    """
    q = np.asarray(q, float)
    if q.ndim == 1:
        return np.array(quat_rows(q.tolist()))
    if len(q) <= 16:         # few states: plain floats beat numpy's per-call overhead
        return np.array([quat_rows(x) for x in q.tolist()]).reshape(len(q), 3, 3)
    return np.moveaxis(np.array(quat_rows(q.T)), (0, 1), (1, 2))


def quat_rows(q):
    """The rows of :func:`quat_to_A` as nested lists (cheaper on plain floats)."""
    w, x, y, z = q
    s = 2.0 / (w * w + x * x + y * y + z * z)
    wx, wy, wz = s * w * x, s * w * y, s * w * z
    xx, xy, xz = s * x * x, s * x * y, s * x * z
    yy, yz, zz = s * y * y, s * y * z, s * z * z
    # This is C^T, C being the active rotation matrix of q.
    return [[1.0 - yy - zz, xy + wz, xz - wy],
            [xy - wz, 1.0 - xx - zz, yz + wx],
            [xz + wy, yz - wx, 1.0 - xx - yy]]


def A_to_quat(A):
    """Unit quaternion (w, x, y, z), w ≥ 0, of the transformation A (inverse of quat_to_A)."""
    C = np.asarray(A, float).T
    tr = np.trace(C)
    cands = np.array([1.0 + tr, 1.0 + 2 * C[0, 0] - tr, 1.0 + 2 * C[1, 1] - tr, 1.0 + 2 * C[2, 2] - tr])
    k = int(np.argmax(cands))
    r = 0.5 * np.sqrt(cands[k])
    if k == 0:
        q = [r, (C[2, 1] - C[1, 2]) / (4 * r), (C[0, 2] - C[2, 0]) / (4 * r), (C[1, 0] - C[0, 1]) / (4 * r)]
    elif k == 1:
        q = [(C[2, 1] - C[1, 2]) / (4 * r), r, (C[0, 1] + C[1, 0]) / (4 * r), (C[0, 2] + C[2, 0]) / (4 * r)]
    elif k == 2:
        q = [(C[0, 2] - C[2, 0]) / (4 * r), (C[0, 1] + C[1, 0]) / (4 * r), r, (C[1, 2] + C[2, 1]) / (4 * r)]
    else:
        q = [(C[1, 0] - C[0, 1]) / (4 * r), (C[0, 2] + C[2, 0]) / (4 * r), (C[1, 2] + C[2, 1]) / (4 * r), r]
    q = np.array(q)
    return q if q[0] >= 0 else -q


def expm_skew(v):
    """exp(ṽ) for a rotation vector v (Rodrigues' formula); shape (3, 3)."""
    v = np.asarray(v, float)
    angle = np.sqrt(v @ v)
    V = skew(v)
    if angle < 1e-8:
        return np.eye(3) + V + 0.5 * V @ V
    return np.eye(3) + np.sin(angle) / angle * V + (1.0 - np.cos(angle)) / angle**2 * V @ V


def log_rotation(Rm):
    """Rotation vectors v with exp(ṽ) = Rm, for Rm of shape (..., 3, 3); returns (..., 3).

    Angles near π are out of scope (the outputs are small rotations from equilibrium).
    """
    Rm = np.asarray(Rm, float)
    if Rm.ndim == 3 and len(Rm) <= 16:      # few matrices: plain floats beat numpy's overhead
        return np.array([_log_one(m) for m in Rm.tolist()]).reshape(len(Rm), 3)
    if Rm.ndim == 2:
        return np.array(_log_one(Rm.tolist()))
    vee = 0.5 * np.stack([Rm[..., 2, 1] - Rm[..., 1, 2],
                          Rm[..., 0, 2] - Rm[..., 2, 0],
                          Rm[..., 1, 0] - Rm[..., 0, 1]], axis=-1)
    s = np.sqrt(np.sum(vee * vee, axis=-1))
    c = 0.5 * (np.trace(Rm, axis1=-2, axis2=-1) - 1.0)
    angle = np.arctan2(s, c)
    # angle / sin(angle), with its series near zero
    factor = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 1.0 + angle**2 / 6.0)
    return vee * factor[..., None]


def _log_one(m):
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
    x, y, z = 0.5 * (m21 - m12), 0.5 * (m02 - m20), 0.5 * (m10 - m01)
    s = math.sqrt(x * x + y * y + z * z)
    angle = math.atan2(s, 0.5 * (m00 + m11 + m22 - 1.0))
    f = angle / s if s > 1e-12 else 1.0 + angle * angle / 6.0
    return [f * x, f * y, f * z]
