import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from numpy.testing import assert_allclose

from cablestation import coords, linear
from cablestation import equilibrium as eqm
from cablestation.nonlinear import Model

from conftest import FT, cases, general_case


def numerical_linearisation(case, e):
    """-M dq''/dq and -M dq''/dq' of the nonlinear right-hand side, by central differences.

    An independent route to K and C: it uses only nonlinear.Model.rhs and the mapping of
    (q, q') to the nonlinear state, not eqs 30-86.
    """
    model = Model(case)
    scale = np.r_[np.ones(3), np.full(3, e.separation), np.ones(3)]
    Jq, Jd = np.zeros((9, 9)), np.zeros((9, 9))
    zero = np.zeros(9)
    for j in range(9):
        d = np.zeros(9)
        d[j] = 1e-5 * scale[j]
        acc = [coords.qddot(model, coords.state_from_q(e, case.Omega, s * d, zero)) for s in (1, -1)]
        Jq[:, j] = (acc[0] - acc[1]) / (2 * d[j])
        d *= abs(case.Omega)
        acc = [coords.qddot(model, coords.state_from_q(e, case.Omega, zero, s * d)) for s in (1, -1)]
        Jd[:, j] = (acc[0] - acc[1]) / (2 * d[j])
    M = linear.linearize(case, e).M
    return -M @ Jq, -M @ Jd


def assert_blocks_close(X, Y, L, rtol):
    """Compare matrices whose rows mix torques and forces and whose columns mix angles and
    lengths: scale length columns by L and compare each row group to its own largest entry."""
    col = np.r_[np.ones(3), np.full(3, L), np.ones(3)]
    for rows in (slice(0, 3), slice(3, 6), slice(6, 9)):
        x, y = X[rows] * col, Y[rows] * col
        assert_allclose(x, y, rtol=0, atol=rtol * max(np.abs(y).max(), 1e-300))


def check_against_nonlinear(case):
    e = eqm.solve(case)
    lm = linear.linearize(case, e)
    K_num, C_num = numerical_linearisation(case, e)
    assert_blocks_close(lm.K, K_num, e.separation, 1e-6)
    assert_blocks_close(lm.C, C_num, e.separation, 1e-6)
    return e, lm


@pytest.mark.parametrize("name", ["fig3", "general"])
def test_linear_model_matches_numerical_linearisation(fig3, name):
    check_against_nonlinear(fig3 if name == "fig3" else general_case())


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_linear_model_matches_numerical_linearisation_on_random_cases(case):
    e, lm = check_against_nonlinear(case)
    check_structure(e, lm)


def check_structure(e, lm):
    scale = np.abs(lm.K).max()
    assert_allclose(lm.M, lm.M.T, atol=0)
    assert np.all(np.linalg.eigvalsh(lm.M) > 0)
    assert_allclose(lm.C, -lm.C.T, atol=1e-12 * np.abs(lm.C).max())
    assert_allclose(lm.K, lm.K.T, atol=1e-9 * scale)
    # K's null space is the rigid rotation of the whole system about z: (A_e z, z x R_e, B_e z).
    v = np.r_[e.A[:, 2], np.cross([0, 0, 1.0], e.R), e.B[:, 2]]
    assert np.abs(lm.K @ v).max() <= 1e-9 * scale * np.abs(v).max()
    s = np.linalg.svd(lm.K * np.r_[np.ones(3), np.full(3, e.separation), np.ones(3)], compute_uv=False)
    assert s[-1] <= 1e-9 * s[0] < s[-2]          # exactly one null direction


def test_structure_on_general_case():
    case = general_case()
    e = eqm.solve(case)
    check_structure(e, linear.linearize(case, e))


def test_K_without_the_S_correction_would_be_wrong():
    # The S^-1, U^-1 post-multiplication (eqs 85-86) matters once the equilibrium angles are not
    # zero: without it K disagrees with the nonlinear model.
    case = general_case()
    e = eqm.solve(case)
    lm = linear.linearize(case, e)
    raw = lm.K_d + eqm.grad_c(case, np.array(e.p))
    K_num, _ = numerical_linearisation(case, e)
    err = np.abs(raw - K_num).max() / np.abs(K_num).max()
    assert err > 1e-4


def test_fig3_modes(fig3):
    modes = linear.linearize(fig3).modes()
    assert not modes.unstable and modes.rigid_count == 2 and modes.null_vectors.shape == (9, 1)
    w = modes.distinct_frequencies()
    assert len(w) == 8
    assert modes.dominant[-1] == "r1"                  # the fastest mode is the axial stretch
    # A rigid tilt of the whole spinning system appears in the spin frame at exactly Omega.
    assert np.min(np.abs(w - fig3.Omega)) < 1e-9


def test_axial_mode_of_centred_parallel_cables_is_exact(fig3):
    # Cables attached in the bodies' y-z planes through the centres, symmetric about them:
    # translation decouples from rotation and the lateral stiffness is sum t / L = m Omega^2
    # (L = |R|), so m(x'' - 2 Omega y' - Omega^2 x) + 4k x = 0 and m(y'' + 2 Omega x') = 0 give
    # exactly omega^2 = 4k/m + 3 Omega^2 for the axial (r1) mode.
    a = fig3.a * [0, 1, 1]
    case = dataclasses.replace(fig3, a=a, b=a.copy(), l0=np.full(4, 188 * FT))
    modes = linear.linearize(case).modes()
    k = case.k[0]
    axial = modes.frequencies[list(modes.dominant).index("r1")]
    assert axial == pytest.approx(np.sqrt(4 * k / case.m + 3 * case.Omega**2), rel=1e-8)


def test_input_matrix_maps_body_torques(fig3):
    lm = linear.linearize(fig3)
    B = lm.state_space().input_matrix
    u = np.array([1.0, 2.0, 3.0, -4.0, 5.0, -6.0])
    qdd = (B @ u)[9:]
    assert_allclose(lm.M @ qdd, np.r_[u[:3], 0, 0, 0, u[3:]], atol=1e-12)
    # and against the nonlinear model: the torque's effect on q'' at equilibrium
    e = lm.equilibrium
    model = Model(fig3)
    y = coords.state_from_q(e, fig3.Omega, np.zeros(9), np.zeros(9))
    base = coords.qddot(model, y)
    model.set_torques(u[:3], u[3:])
    assert_allclose(coords.qddot(model, y) - base, qdd, rtol=1e-9, atol=1e-15)


def numerical_B_l(case, e):
    """M dq''/dl0 of the nonlinear right-hand side at equilibrium, by central differences in
    each cable's unstretched length (nonlinear.Model with its winch input, not eqs 30-86)."""
    model = Model(case)
    M = linear.linearize(case, e).M
    y = coords.state_from_q(e, case.Omega, np.zeros(9), np.zeros(9))
    out = np.zeros((9, case.N))
    for i in range(case.N):
        d = np.zeros(case.N)
        d[i] = 1e-6 * case.l0[i]
        acc = []
        for s in (1, -1):
            model.set_cables(0.0, case.l0 + s * d, np.zeros(case.N), np.ones(case.N, bool))
            acc.append(coords.qddot(model, y))
        out[:, i] = M @ (acc[0] - acc[1]) / (2 * d[i])
    return out


@pytest.mark.parametrize("name", ["fig3", "general"])
def test_winch_input_matrix_matches_the_nonlinear_model(fig3, name):
    case = fig3 if name == "fig3" else general_case()
    e = eqm.solve(case)
    lm = linear.linearize(case, e)
    assert lm.B_l.shape == (9, case.N)
    B_num = numerical_B_l(case, e)
    for rows in (slice(0, 3), slice(3, 6), slice(6, 9)):
        assert_allclose(lm.B_l[rows], B_num[rows], rtol=0, atol=1e-7 * np.abs(B_num[rows]).max())
    # paying out all cables of fig3 together moves the bodies apart only (no tilt)
    if name == "fig3":
        f = lm.B_l @ np.ones(4)
        assert abs(f[3]) > 0 and np.abs(np.delete(f, 3)).max() <= 1e-9 * abs(f[3])


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_winch_input_matrix_on_random_cases(case):
    e = eqm.solve(case)
    B_num = numerical_B_l(case, e)
    B_l = linear.linearize(case, e).B_l
    for rows in (slice(0, 3), slice(3, 6), slice(6, 9)):
        assert_allclose(B_l[rows], B_num[rows], rtol=0, atol=1e-7 * np.abs(B_num[rows]).max())


def test_static_response_to_a_payout_matches_the_new_equilibrium(fig3):
    # K δq = B_l δl0 to first order: the equilibrium of fig3 with all cables 1 mm longer
    e = eqm.solve(fig3)
    lm = linear.linearize(fig3, e)
    dl = 1e-3
    e2 = eqm.solve(dataclasses.replace(fig3, l0=fig3.l0 + dl))
    dq = np.linalg.lstsq(lm.K, lm.B_l @ np.full(4, dl), rcond=None)[0]
    assert dq[3] == pytest.approx(e2.separation - e.separation, rel=1e-3)
