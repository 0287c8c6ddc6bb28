import numpy as np
from numpy.testing import assert_allclose

from cablestation import rotations as rot


def test_euler123_is_the_product_of_elementary_rotations():
    phi = np.array([0.3, -0.5, 1.1])
    c, s = np.cos(phi), np.sin(phi)
    A1 = np.array([[1, 0, 0], [0, c[0], s[0]], [0, -s[0], c[0]]])
    A2 = np.array([[c[1], 0, -s[1]], [0, 1, 0], [s[1], 0, c[1]]])
    A3 = np.array([[c[2], s[2], 0], [-s[2], c[2], 0], [0, 0, 1]])
    assert_allclose(rot.euler123(phi), A3 @ A2 @ A1, atol=1e-15)


def test_partials_match_complex_step():
    phi = np.array([0.3, -0.5, 1.1])
    P = rot.euler123_partials(phi)
    for k in range(3):
        dphi = np.zeros(3, complex)
        dphi[k] = 1e-30j
        assert_allclose(rot.euler123(phi + dphi).imag / 1e-30, P[:, :, k], atol=1e-15)


def test_S_maps_euler_rates_to_body_rates():
    # dA/dt = -(S phidot)~ A  (eq 68 with the spin term removed)
    phi, rate = np.array([0.2, 0.4, -0.7]), np.array([0.3, -0.1, 0.2])
    h = 1e-6
    dA = (rot.euler123(phi + h * rate) - rot.euler123(phi - h * rate)) / (2 * h)
    assert_allclose(dA, -rot.skew(rot.S_matrix(phi) @ rate) @ rot.euler123(phi), atol=1e-9)


def test_quaternion_round_trip_and_normalisation():
    A = rot.euler123(np.array([2.0, -1.2, 2.9]))
    q = rot.A_to_quat(A)
    assert_allclose(np.linalg.norm(q), 1.0, rtol=1e-15)
    assert_allclose(rot.quat_to_A(3.0 * q), A, atol=1e-15)


def test_log_inverts_exp():
    v = np.array([[0.2, -0.1, 0.4], [1e-9, 0, 0], [0, 0, 0]])
    assert_allclose(rot.log_rotation(np.array([rot.expm_skew(x) for x in v])), v, atol=1e-15)


def test_log_rotation_batch_paths_agree():
    rng = np.random.default_rng(1)
    v = rng.normal(0, 0.5, (40, 3))
    mats = np.array([rot.expm_skew(x) for x in v])
    assert_allclose(rot.log_rotation(mats), v, atol=1e-13)          # numpy path (n > 16)
    assert_allclose(rot.log_rotation(mats[:5]), v[:5], atol=1e-13)  # float path
    assert_allclose(rot.log_rotation(mats[0]), v[0], atol=1e-13)
    q = np.array([rot.A_to_quat(m.T) for m in mats])
    assert_allclose(rot.quat_to_A(q), np.transpose(mats, (0, 2, 1)), atol=1e-14)
    assert_allclose(rot.quat_to_A(q[:3]), np.transpose(mats[:3], (0, 2, 1)), atol=1e-14)
