"""Small float64 numpy rotation helpers for the kit builder."""

from __future__ import annotations

import numpy as np


def rotvec_to_matrix(r: np.ndarray) -> np.ndarray:
    """Rodrigues' formula, [..., 3] -> [..., 3, 3]."""
    r = np.asarray(r, dtype=np.float64)
    theta = np.linalg.norm(r, axis=-1)[..., None, None]
    k = np.zeros(r.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2] = -r[..., 2], r[..., 1]
    k[..., 1, 0], k[..., 1, 2] = r[..., 2], -r[..., 0]
    k[..., 2, 0], k[..., 2, 1] = -r[..., 1], r[..., 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(theta < 1e-8, 1.0 - theta**2 / 6, np.sin(theta) / theta)
        b = np.where(theta < 1e-8, 0.5 - theta**2 / 24, (1 - np.cos(theta)) / theta**2)
    return np.eye(3) + a * k + b * (k @ k)


def matrix_to_rotvec(m: np.ndarray) -> np.ndarray:
    """Inverse of rotvec_to_matrix for one rotation (angle in [0, pi]), via the quaternion."""
    m = np.asarray(m, dtype=np.float64)
    # Shepperd's method: pick the largest quaternion component for stability.
    tr = np.trace(m)
    cands = [tr, m[0, 0], m[1, 1], m[2, 2]]
    i = int(np.argmax(cands))
    if i == 0:
        w = 0.5 * np.sqrt(1 + tr)
        x, y, z = (m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), (m[1, 0] - m[0, 1]) / (4 * w)
    elif i == 1:
        x = 0.5 * np.sqrt(1 + 2 * m[0, 0] - tr)
        w, y, z = (m[2, 1] - m[1, 2]) / (4 * x), (m[0, 1] + m[1, 0]) / (4 * x), (m[0, 2] + m[2, 0]) / (4 * x)
    elif i == 2:
        y = 0.5 * np.sqrt(1 + 2 * m[1, 1] - tr)
        w, x, z = (m[0, 2] - m[2, 0]) / (4 * y), (m[0, 1] + m[1, 0]) / (4 * y), (m[1, 2] + m[2, 1]) / (4 * y)
    else:
        z = 0.5 * np.sqrt(1 + 2 * m[2, 2] - tr)
        w, x, y = (m[1, 0] - m[0, 1]) / (4 * z), (m[0, 2] + m[2, 0]) / (4 * z), (m[1, 2] + m[2, 1]) / (4 * z)
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    v = np.array([x, y, z])
    s = np.linalg.norm(v)
    if s < 1e-12:
        return 2.0 * v  # small angle: rotvec ~ 2 * vector part
    return v / s * (2.0 * np.arctan2(s, w))


def axis_angle(axis, degrees: float) -> np.ndarray:
    a = np.asarray(axis, dtype=np.float64)
    return rotvec_to_matrix(a / np.linalg.norm(a) * np.radians(degrees))


def min_rotation(a, b) -> np.ndarray:
    """The rotation of smallest angle taking direction a to direction b."""
    a = np.asarray(a, np.float64) / np.linalg.norm(a)
    b = np.asarray(b, np.float64) / np.linalg.norm(b)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis)
    if s < 1e-12:
        return np.eye(3)
    return rotvec_to_matrix(axis / s * np.arctan2(s, np.dot(a, b)))


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)
