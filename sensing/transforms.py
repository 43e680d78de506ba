"""Rigid transforms and Z-Y-X Euler angles, as the seed paper writes them.

R = Rz(gamma) Ry(beta) Rx(alpha); a pose vector is [x, y, z, alpha, beta, gamma].
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "euler_zyx_from_matrix",
    "invert",
    "matrix_from_euler_zyx",
    "pose_matrix",
    "pose_vector",
    "rot_x",
    "rot_y",
    "rot_z",
    "transform_points",
    "yaw_only",
]


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(b: float) -> np.ndarray:
    c, s = np.cos(b), np.sin(b)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(g: float) -> np.ndarray:
    c, s = np.cos(g), np.sin(g)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def matrix_from_euler_zyx(alpha: float, beta: float, gamma: float) -> np.ndarray:
    """R = Rz(gamma) @ Ry(beta) @ Rx(alpha)."""
    return rot_z(gamma) @ rot_y(beta) @ rot_x(alpha)


def euler_zyx_from_matrix(R: np.ndarray) -> np.ndarray:
    """[alpha, beta, gamma] with R = Rz(gamma) Ry(beta) Rx(alpha), beta in [-pi/2, pi/2]."""
    beta = float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0)))
    alpha = float(np.arctan2(R[2, 1], R[2, 2]))
    gamma = float(np.arctan2(R[1, 0], R[0, 0]))
    return np.array([alpha, beta, gamma])


def pose_matrix(position: np.ndarray, rpy: np.ndarray) -> np.ndarray:
    """4x4 pose from a position and [alpha, beta, gamma] (Z-Y-X)."""
    T = np.eye(4)
    T[:3, :3] = matrix_from_euler_zyx(*np.asarray(rpy, dtype=float))
    T[:3, 3] = np.asarray(position, dtype=float)
    return T


def pose_vector(T: np.ndarray) -> np.ndarray:
    """[x, y, z, alpha, beta, gamma] of a 4x4 pose."""
    return np.concatenate([T[:3, 3], euler_zyx_from_matrix(T[:3, :3])])


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform (no general matrix inverse needed)."""
    Ti = np.eye(4)
    Ti[:3, :3] = T[:3, :3].T
    Ti[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return Ti


def yaw_only(T: np.ndarray) -> np.ndarray:
    """The floating base of a foot pose: same origin, roll and pitch removed."""
    gamma = euler_zyx_from_matrix(T[:3, :3])[2]
    B = np.eye(4)
    B[:3, :3] = rot_z(gamma)
    B[:3, 3] = T[:3, 3]
    return B


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to (N, 3) points (or (N, 2) points on z = 0)."""
    P = np.asarray(points, dtype=float)
    if P.shape[1] == 2:
        P = np.hstack([P, np.zeros((P.shape[0], 1))])
    return P @ T[:3, :3].T + T[:3, 3]
