"""Attitude quaternions, scalar first, aerospace 3-2-1 Euler order (thesis Appendix A.3).

Convention: ``q = (q0, q1, q2, q3)`` with q0 the scalar part. The quaternion built from
roll, pitch, yaw (phi, theta, psi) by :func:`quat_from_euler` rotates body-frame vectors
(x forward, y right, z down) into the NED frame: ``v_ned = q v_body q^-1``
(:func:`rotate_vector`), the rotation being yaw about z, then pitch about the new y, then
roll about the new x (order 3-2-1). This is the thesis's ``quat_from_euler`` (A.3.1) and
``rotate_a_vector_by_a_quat`` (A.3.2), vectorised over a leading sample dimension, and
equals ``scipy.spatial.transform.Rotation.from_euler("ZYX", [yaw, pitch, roll])``.

Note on A.3.2 as printed: the listing (as it survives in the thesis text) has
``t6 = -q(2)*q(3)`` (i.e. -q1 q2) and ``(t5 - t10)`` as the v2 coefficient of the second
component; with either, the map is not a rotation (not orthogonal, see
``tests/test_quaternion.py``). The Wikipedia pseudo-code the listing cites has
``t6 = +q1 q2`` and ``(t5 + t10)``, which is what is implemented here and what the
tests check against scipy. Both are most likely slips of the PDF-to-text conversion.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["quat_from_euler", "quat_conjugate", "quat_multiply", "rotate_vector", "quat_to_dcm"]


def quat_from_euler(euler_rad: npt.ArrayLike) -> np.ndarray:
    """Scalar-first quaternion from roll, pitch, yaw (3-2-1), thesis A.3.1.

    Parameters
    ----------
    euler_rad : array_like, [..., 3]
        Roll phi, pitch theta, yaw psi [rad].

    Returns
    -------
    ndarray, [..., 4]
        Unit quaternion (q0, q1, q2, q3), q0 scalar; rotates body vectors into NED.
    """
    e = np.asarray(euler_rad, dtype=float)
    if e.shape[-1:] != (3,):
        raise ValueError(f"euler_rad must have a last dimension of 3 (roll, pitch, yaw), got shape {e.shape}")
    half = 0.5 * e
    s1, s2, s3 = np.sin(half[..., 0]), np.sin(half[..., 1]), np.sin(half[..., 2])
    c1, c2, c3 = np.cos(half[..., 0]), np.cos(half[..., 1]), np.cos(half[..., 2])
    # A.3.1, with 1 = roll, 2 = pitch, 3 = yaw
    q0 = c3 * c2 * c1 + s3 * s2 * s1
    q1 = c3 * c2 * s1 - s3 * s2 * c1
    q2 = c3 * s2 * c1 + s3 * c2 * s1
    q3 = s3 * c2 * c1 - c3 * s2 * s1
    return np.stack([q0, q1, q2, q3], axis=-1)


def quat_conjugate(q: npt.ArrayLike) -> np.ndarray:
    """Conjugate (the inverse, for a unit quaternion): vector part negated. [..., 4]."""
    qq = np.array(q, dtype=float, copy=True)
    qq[..., 1:] *= -1.0
    return qq


def quat_multiply(p: npt.ArrayLike, q: npt.ArrayLike) -> np.ndarray:
    """Hamilton product ``p q`` of scalar-first quaternions, broadcasting over [..., 4]."""
    a = np.asarray(p, dtype=float)
    b = np.asarray(q, dtype=float)
    a0, a1, a2, a3 = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    b0, b1, b2, b3 = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
        ],
        axis=-1,
    )


def rotate_vector(q: npt.ArrayLike, vec: npt.ArrayLike) -> np.ndarray:
    """Rotate ``vec`` by the unit quaternion ``q``: ``q vec q^-1`` (thesis A.3.2).

    Parameters
    ----------
    q : array_like, [..., 4]
        Unit quaternion, scalar first.
    vec : array_like, [..., 3]
        Vector(s) to rotate (for the attitude quaternion: body frame -> NED).

    Returns
    -------
    ndarray, [..., 3]
        Rotated vector(s). NaN in either argument gives NaN in that row.
    """
    qa = np.asarray(q, dtype=float)
    v = np.asarray(vec, dtype=float)
    q0, q1, q2, q3 = qa[..., 0], qa[..., 1], qa[..., 2], qa[..., 3]
    # temporaries as in A.3.2 (t6 = +q1 q2 and t5 + t10, see the module docstring)
    t2 = q0 * q1
    t3 = q0 * q2
    t4 = q0 * q3
    t5 = -q1 * q1
    t6 = q1 * q2
    t7 = q1 * q3
    t8 = -q2 * q2
    t9 = q2 * q3
    t10 = -q3 * q3
    v1, v2, v3 = v[..., 0], v[..., 1], v[..., 2]
    r1 = 2.0 * ((t8 + t10) * v1 + (t6 - t4) * v2 + (t3 + t7) * v3) + v1
    r2 = 2.0 * ((t4 + t6) * v1 + (t5 + t10) * v2 + (t9 - t2) * v3) + v2
    r3 = 2.0 * ((t7 - t3) * v1 + (t2 + t9) * v2 + (t5 + t8) * v3) + v3
    return np.stack([r1, r2, r3], axis=-1)


def quat_to_dcm(q: npt.ArrayLike) -> np.ndarray:
    """Direction-cosine matrix [..., 3, 3] of a unit quaternion (``R @ v == rotate_vector(q, v)``)."""
    eye = np.eye(3)
    qa = np.asarray(q, dtype=float)
    cols = [rotate_vector(qa, eye[i]) for i in range(3)]
    return np.stack(cols, axis=-1)
