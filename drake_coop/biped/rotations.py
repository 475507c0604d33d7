"""Rotation vectors, matrices and quaternions (Rodrigues' formula) for the walking loop's inner loops.

scipy's ``Rotation`` costs 20-50 us per conversion in argument checks, which the closed loop on the
plant pays thousands of times per step; these are the same maps in a few numpy operations.

Examples
--------
>>> R = rotvec_to_matrix([0.1, -0.2, 0.3])
>>> bool(np.allclose(matrix_to_rotvec(R), [0.1, -0.2, 0.3]))
True
>>> q = matrix_to_quat_xyzw(R)
>>> round(float(np.linalg.norm(q)), 12)
1.0
"""

from __future__ import annotations

import numpy as np

__all__ = ["rotvec_to_matrix", "matrix_to_rotvec", "matrix_to_quat_xyzw"]


def rotvec_to_matrix(v) -> np.ndarray:
    """The rotation matrix of the rotation vector ``v`` (axis times angle, rad)."""
    v = np.asarray(v, float).reshape(3)
    a = float(np.sqrt(v @ v))
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    if a < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + (np.sin(a) / a) * K + ((1.0 - np.cos(a)) / (a * a)) * (K @ K)


def matrix_to_quat_xyzw(R) -> np.ndarray:
    """The unit quaternion ``[x, y, z, w]`` (w >= 0) of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, float).reshape(3, 3)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    i = int(np.argmax([tr, R[0, 0], R[1, 1], R[2, 2]]))
    if i == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = np.array([(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s])
    elif i == 1:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s])
    elif i == 2:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s])
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def matrix_to_rotvec(R) -> np.ndarray:
    """The rotation vector (angle in [0, pi]) of a rotation matrix."""
    q = matrix_to_quat_xyzw(R)
    s = float(np.linalg.norm(q[:3]))
    if s < 1e-12:
        return 2.0 * q[:3]
    return (2.0 * np.arctan2(s, q[3]) / s) * q[:3]
