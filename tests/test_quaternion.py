"""Tests of thermaltrack.sensing.quaternion against scipy.spatial.transform.Rotation."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from thermaltrack.sensing.quaternion import (
    quat_conjugate,
    quat_from_euler,
    quat_multiply,
    quat_to_dcm,
    rotate_vector,
)

RNG = np.random.default_rng(20100)
N = 500
EULER = np.column_stack([
    RNG.uniform(-np.pi, np.pi, N),            # roll
    RNG.uniform(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3, N),  # pitch
    RNG.uniform(-np.pi, np.pi, N),            # yaw
])
VEC = RNG.normal(size=(N, 3)) * 10.0


def _scipy(euler):
    # intrinsic z-y'-x'' (yaw, pitch, roll) = aerospace 3-2-1, body -> NED
    return Rotation.from_euler("ZYX", np.column_stack([euler[:, 2], euler[:, 1], euler[:, 0]]))


def test_quaternion_matches_scipy_up_to_sign():
    q = quat_from_euler(EULER)
    ref = _scipy(EULER).as_quat(scalar_first=True)
    sign = np.sign(np.sum(q * ref, axis=1))[:, None]
    np.testing.assert_allclose(q, sign * ref, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)


def test_rotation_matches_scipy():
    q = quat_from_euler(EULER)
    np.testing.assert_allclose(rotate_vector(q, VEC), _scipy(EULER).apply(VEC), atol=1e-10)
    np.testing.assert_allclose(quat_to_dcm(q), _scipy(EULER).as_matrix(), atol=1e-12)


def test_conjugate_inverts_and_product_composes():
    q = quat_from_euler(EULER)
    back = rotate_vector(quat_conjugate(q), rotate_vector(q, VEC))
    np.testing.assert_allclose(back, VEC, atol=1e-10)
    ident = quat_multiply(q, quat_conjugate(q))
    np.testing.assert_allclose(ident, np.tile([1.0, 0, 0, 0], (N, 1)), atol=1e-12)
    p = quat_from_euler(EULER[::-1])
    composed = rotate_vector(quat_multiply(p, q), VEC)
    np.testing.assert_allclose(composed, rotate_vector(p, rotate_vector(q, VEC)), atol=1e-10)
    # sandwich product gives the same as the closed form of A.3.2
    vq = np.column_stack([np.zeros(N), VEC])
    sandwich = quat_multiply(quat_multiply(q, vq), quat_conjugate(q))[:, 1:]
    np.testing.assert_allclose(sandwich, rotate_vector(q, VEC), atol=1e-10)


def test_physical_cases():
    g_body_level = np.array([0.0, 0.0, -9.80665])  # accelerometer at rest, level
    q = quat_from_euler([0.0, 0.0, 1.234])  # any heading
    np.testing.assert_allclose(rotate_vector(q, g_body_level), g_body_level, atol=1e-12)
    # yaw 90 deg: body x (nose) points east
    np.testing.assert_allclose(rotate_vector(quat_from_euler([0, 0, np.pi / 2]), [1.0, 0, 0]), [0, 1.0, 0], atol=1e-12)
    # pitch up 30 deg: nose has a negative down component
    np.testing.assert_allclose(rotate_vector(quat_from_euler([0, np.pi / 6, 0]), [1.0, 0, 0]),
                               [np.cos(np.pi / 6), 0, -0.5], atol=1e-12)
    # right bank 30 deg: body z (down through the floor) tilts toward the east (y) -- (0, -sin, cos)
    np.testing.assert_allclose(rotate_vector(quat_from_euler([np.pi / 6, 0, 0]), [0, 0, 1.0]),
                               [0, -0.5, np.cos(np.pi / 6)], atol=1e-12)


def _rotate_as_printed(q, v):
    """A.3.2 exactly as the thesis text prints it (t6 = -q1 q2, t5 - t10)."""
    q0, q1, q2, q3 = q
    t2, t3, t4, t5, t6, t7, t8, t9, t10 = q0*q1, q0*q2, q0*q3, -q1*q1, -q1*q2, q1*q3, -q2*q2, q2*q3, -q3*q3
    return np.array([
        2 * ((t8 + t10) * v[0] + (t6 - t4) * v[1] + (t3 + t7) * v[2]) + v[0],
        2 * ((t4 + t6) * v[0] + (t5 - t10) * v[1] + (t9 - t2) * v[2]) + v[1],
        2 * ((t7 - t3) * v[0] + (t2 + t9) * v[1] + (t5 + t8) * v[2]) + v[2],
    ])


def test_listing_as_printed_is_not_a_rotation():
    # The documented deviation: the printed temporaries do not preserve length.
    q = quat_from_euler([0.3, 0.2, 0.9])
    v = np.array([3.0, 4.0, 0.0])
    assert abs(np.linalg.norm(_rotate_as_printed(q, v)) - 5.0) > 0.05
    assert np.linalg.norm(rotate_vector(q, v)) == pytest.approx(5.0, abs=1e-12)


def test_nan_propagates_per_row():
    e = EULER[:4].copy()
    e[1, 0] = np.nan
    r = rotate_vector(quat_from_euler(e), VEC[:4])
    assert np.all(np.isnan(r[1])) and np.all(np.isfinite(r[[0, 2, 3]]))


def test_bad_shape():
    with pytest.raises(ValueError, match="last dimension of 3"):
        quat_from_euler([0.0, 0.1])
