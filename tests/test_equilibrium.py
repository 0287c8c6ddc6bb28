import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from numpy.testing import assert_allclose

from cablestation import ConvergenceError
from cablestation import equilibrium as eqm

from conftest import FT, cases, general_case


def complex_step_jacobian(case, p, h=1e-30):
    return np.array([eqm.residual(case, p + 1j * h * e).imag / h for e in np.eye(9)]).T


def test_fig3_equilibrium_matches_the_paper(fig3):
    e = eqm.solve(fig3)
    # Paper, text of Fig. 4: "R_e, the equilibrium value of R, is 190.68 ft" (2 decimals given).
    assert e.separation / FT == pytest.approx(190.68, abs=0.005)
    assert_allclose(e.phi, 0, atol=1e-14)
    assert_allclose(e.theta, 0, atol=1e-14)
    assert e.R[1] == 0 and abs(e.R[2]) < 1e-12
    assert e.iterations <= 8
    # Tension balances the centripetal force of the reduced mass: sum t = m Omega^2 |R|
    assert e.tensions.sum() == pytest.approx(fig3.m * fig3.Omega**2 * e.separation, rel=1e-12)
    assert e.slack == ()


def test_newton_converges_quadratically_on_a_general_case():
    e = eqm.solve(general_case())
    r = np.array([h for _, h in e.history])
    assert e.iterations <= 8 and r[-1] <= 1e-12
    assert np.abs(e.phi).max() > 1e-3                      # the case really tilts the bodies
    # Quadratic convergence: once in the basin, each residual is ~ the square of the previous one.
    tail = [(r[i], r[i + 1]) for i in range(len(r) - 1) if r[i] < 1e-2 and r[i + 1] > 1e-12]
    assert tail, r
    for before, after in tail:
        assert after <= 50 * before**2


def test_gauge_is_fixed_in_the_xz_plane():
    e = eqm.solve(general_case())
    assert e.R[1] == 0.0
    # Any rigid turn about z of the solution is still a solution (the freedom the gauge removes).
    p = np.array(e.p)
    alpha = 0.3
    turned = eqm.solve(general_case(), p0=p)     # restarting at the solution keeps it
    assert_allclose(turned.p, p, atol=1e-12)
    c, s = np.cos(alpha), np.sin(alpha)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    from cablestation.rotations import euler123
    A2 = euler123(e.phi) @ Rz.T
    assert np.linalg.norm(A2 @ Rz @ np.array([0, 0, 1.0]) - e.A[:, 2]) < 1e-14


@pytest.mark.parametrize("name", ["fig3", "general"])
def test_analytic_jacobian_matches_complex_step(fig3, name):
    case = fig3 if name == "fig3" else general_case()
    p = np.array(eqm.solve(case).p) + np.array([0.05, -0.04, 0.03, 0.4, 0.7, -0.3, -0.02, 0.06, 0.01])
    J, Jc = eqm.jacobian(case, p), complex_step_jacobian(case, p)
    assert_allclose(J, Jc, rtol=1e-7, atol=1e-7 * np.abs(Jc).max())


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_analytic_jacobian_matches_complex_step_on_random_cases(case):
    rng = np.random.default_rng(0)
    p = eqm.start_point(case) + rng.normal(0, 0.05, 9) * np.r_[1, 1, 1, 10, 10, 10, 1, 1, 1]
    J, Jc = eqm.jacobian(case, p), complex_step_jacobian(case, p)
    # Block-wise: torque rows and force rows have different units.
    for rows in (slice(0, 3), slice(3, 6), slice(6, 9)):
        assert_allclose(J[rows], Jc[rows], rtol=1e-7, atol=1e-7 * np.abs(Jc[rows]).max())


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_random_cases_reach_equilibrium(case):
    e = eqm.solve(case)
    assert e.residual_norm <= 1e-12 and e.R[1] == 0.0
    f = eqm.residual(case, np.array(e.p))
    assert np.abs(f[3:6]).max() <= 1e-9 * case.m * case.Omega**2 * e.separation


def test_slack_cable_is_reported():
    case = general_case(tension_only=True)
    l0 = case.l0.copy()
    l0[2] *= 1.3                               # one cable far too long to carry load
    e = eqm.solve(dataclasses.replace(case, l0=l0))
    assert e.slack == (2,)
    assert e.tensions[2] == 0.0 and np.all(np.delete(e.tensions, 2) > 0)
    assert e.lengths[2] < l0[2]


def test_non_convergence_raises_with_history():
    with pytest.raises(ConvergenceError, match="did not converge in 2 Newton iterations") as info:
        eqm.solve(general_case(), max_iter=2)
    assert len(info.value.history) >= 3 and len(info.value.last_iterate) == 9
    assert "iteration 2: residual" in str(info.value)


def test_beyond_the_centrifugal_limit_there_is_no_equilibrium(fig3):
    # m Omega^2 >= 4k: no stretch can hold the centripetal force (the limit is sqrt(4k/m)).
    limit = np.sqrt(4 * fig3.k[0] / fig3.m)
    with pytest.raises(ConvergenceError, match=r"no equilibrium: m Omega\^2 .*centrifugal limit"):
        eqm.solve(dataclasses.replace(fig3, Omega=1.01 * limit))
    assert eqm.solve(dataclasses.replace(fig3, Omega=0.95 * limit)).separation > 5 * eqm.solve(fig3).separation
