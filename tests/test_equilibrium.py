import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from numpy.testing import assert_allclose

from cablestation import ConvergenceError, NoEquilibriumError
from cablestation import equilibrium as eqm
from cablestation.rotations import euler123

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
    # Parallel cables: f_x is linear in x, so the scalar pre-stretch is exact in one step and
    # the 9x9 Newton has nothing left to do.
    assert (e.iterations, e.stretch_iterations, e.continuation_steps) == (0, 1, 0)
    # Tension balances the centripetal force of the reduced mass: sum t = m Omega^2 |R|
    assert e.tensions.sum() == pytest.approx(fig3.m * fig3.Omega**2 * e.separation, rel=1e-12)
    assert e.slack == () and e.active.all() and e.notes == ()


def test_newton_converges_quadratically_on_a_general_case():
    e = eqm.solve(general_case())
    r = np.array([h for label, h in e.history if label.startswith("newton ")])   # Newton from the design
    assert r[-1] <= 1e-12 and len(r) <= 6
    assert np.abs(e.phi).max() > 1e-3                      # the case really tilts the bodies
    # Quadratic convergence: once in the basin, each residual is ~ the square of the previous one.
    tail = [(r[i], r[i + 1]) for i in range(len(r) - 1) if r[i] < 1e-2 and r[i + 1] > 1e-14]
    assert tail, r
    for before, after in tail:
        assert after <= 50 * before**2


def euler123_of(Am):
    """Angles of A = euler123(phi), for |phi2| < pi/2 (the inverse of rotations.euler123)."""
    phi = np.array([np.arctan2(-Am[2, 1], Am[2, 2]), np.arcsin(Am[2, 0]), np.arctan2(-Am[1, 0], Am[0, 0])])
    assert_allclose(euler123(phi), Am, atol=1e-14)
    return phi


def test_gauge_a_turned_solution_is_a_solution_and_the_solver_returns_y_0():
    case = general_case()
    e = eqm.solve(case)
    assert e.R[1] == 0.0
    # Turn the whole equilibrium by alpha about the spin axis: attitudes A Rz^T, B Rz^T, R -> Rz R.
    alpha = 0.3
    c, s = np.cos(alpha), np.sin(alpha)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    turned = np.r_[euler123_of(e.A @ Rz.T), Rz @ e.R, euler123_of(e.B @ Rz.T)]
    assert turned[4] != 0 and np.abs(turned - np.array(e.p)).max() > 0.1
    ref, floor = eqm.tolerances(case, turned)
    assert np.all(np.abs(eqm.residual(case, turned)) <= e.tol * ref + floor)   # still an equilibrium
    again = eqm.solve(case, p0=turned)                                        # the gauge brings it back
    assert_allclose(again.p, e.p, atol=1e-9)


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
    assert e.R[1] == 0.0
    ref, floor = eqm.tolerances(case, np.array(e.p))
    assert np.all(np.abs(eqm.residual(case, np.array(e.p))) <= e.tol * ref + floor)


def test_slack_cable_is_reported():
    case = general_case(tension_only=True)
    l0 = case.l0.copy()
    l0[2] *= 1.3                               # one cable far too long to carry load
    e = eqm.solve(dataclasses.replace(case, l0=l0))
    assert e.slack == (2,) and e.active.tolist() == [True, True, False, True]
    assert e.tensions[2] == 0.0 and np.all(np.delete(e.tensions, 2) > 0)
    assert e.lengths[2] < l0[2]


def test_non_convergence_raises_saying_what_was_tried():
    with pytest.raises(ConvergenceError, match="equilibrium not found: globalised Newton") as info:
        eqm.solve(general_case(), max_iter=1)
    msg = str(info.value)
    assert len(msg.splitlines()) <= 2 and "max_iter" in msg and "tol" in msg and "--" not in msg
    assert len(info.value.history) >= 3 and len(info.value.last_iterate) == 9
    assert "newton 1: scaled residual" in info.value.details()


@pytest.mark.parametrize("kwargs, errmsg", [({"tol": 0.0}, "tol: must be"), ({"tol": 1.0}, "tol: must be"),
                                            ({"max_iter": 0}, "max_iter: must be"),
                                            ({"p0": [0.0] * 8}, "p0: expected 9 finite")])
def test_bad_solver_options_are_refused(fig3, kwargs, errmsg):
    with pytest.raises(ValueError, match=errmsg):
        eqm.solve(fig3, **kwargs)


def test_beyond_the_centrifugal_limit_there_is_no_equilibrium(fig3):
    # Four parallel cables: the limit is sqrt(4k/m), where the axial stiffness 4k - m Omega^2 vanishes.
    limit = np.sqrt(4 * fig3.k[0] / fig3.m)
    assert eqm.centrifugal_limit(fig3) == pytest.approx(limit, rel=1e-15)
    with pytest.raises(NoEquilibriumError, match=rf"centrifugal limit {limit:.6g} rad/s = sqrt\(sum k_i / m\)"):
        eqm.solve(dataclasses.replace(fig3, Omega=1.01 * limit))
    # Just below it the exact parallel-cable answer x = 4k (l0 - d) / (4k - m Omega^2) holds.
    near = dataclasses.replace(fig3, Omega=0.95 * limit)
    d = fig3.b[0, 0] - fig3.a[0, 0]
    x = 4 * fig3.k[0] * (fig3.l0[0] - d) / (4 * fig3.k[0] - fig3.m * near.Omega**2)
    assert eqm.solve(near).separation == pytest.approx(x, rel=1e-9)
