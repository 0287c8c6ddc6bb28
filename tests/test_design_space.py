"""Any design a user writes (issue 7): a generated corpus, each equilibrium checked independently
by the nonlinear model, plus the regressions that failed before."""

import dataclasses

import numpy as np
import pytest
from design_corpus import corpus

from cablestation import ConvergenceError, NoEquilibriumError, coords
from cablestation import equilibrium as eqm
from cablestation.case import Body, Case
from cablestation.nonlinear import Model
from cablestation.rotations import expm_skew

CHECK_FACTOR = 4.0
"""The nonlinear model's arithmetic rounds differently from the residual's (quaternions instead
of Euler angles, a different summation order): allow a few of the solver's floors."""


def check_rest_state(case, e):
    """The nonlinear RHS (eqs 1-15) at the equilibrium with zero perturbation must vanish: the
    body torques I ω̇, the force m R̈ to the floor-aware tolerance, the kinematic rates to rounding."""
    y = coords.state_from_q(e, case.Omega, np.zeros(9), np.zeros(9))
    dy = Model(case).rhs(0.0, y)
    balance = np.r_[case.body1.inertia @ dy[4:7], case.m * dy[10:13], case.body2.inertia @ dy[17:20]]
    ref, floor = eqm.tolerances(case, np.array(e.p), e.active)
    worst = np.max(np.abs(balance) / (e.tol * ref + floor))
    assert worst <= CHECK_FACTOR, f"{case.name} ({case.description}): RHS {worst:.3g} x the tolerance"
    assert np.abs(dy[7:10]).max() == 0.0                       # Rdot = 0 in the state
    assert np.abs(np.r_[dy[0:4], dy[13:17]]).max() <= 1e-12 * abs(case.Omega)


def solve_and_check(case):
    e = eqm.solve(case)
    check_rest_state(case, e)
    assert e.R[1] == 0.0 and np.all(e.tensions[~e.active] == 0)
    if case.tension_only:
        assert np.all(e.tensions >= 0) and np.all(e.lengths[e.active] >= case.l0[e.active])
    return e


@pytest.mark.parametrize("case", corpus(24, seed=11), ids=lambda c: c.name)
def test_generated_designs_solve_and_pass_the_nonlinear_check(case):
    solve_and_check(case)


@pytest.mark.slow
@pytest.mark.parametrize("case", corpus(300, seed=7), ids=lambda c: c.name)
def test_large_corpus_solves_and_passes_the_nonlinear_check(case):
    solve_and_check(case)


@pytest.mark.parametrize("case", corpus(8, seed=5, beyond=True), ids=lambda c: c.name)
def test_designs_beyond_the_centrifugal_limit_raise_no_equilibrium(case):
    with pytest.raises(NoEquilibriumError, match="centrifugal limit") as info:
        eqm.solve(case)
    assert info.value.limit == pytest.approx(np.sqrt(np.sum(case.k) / case.m), rel=1e-12)
    assert info.value.Omega >= info.value.limit


@pytest.mark.xfail(strict=True, raises=ConvergenceError,
                   reason="known limit: two-sided cables cut 1 % apart at strains below ~3e-6 are a prestressed "
                          "structure; continuation does not reach its equilibrium (issue 7, open)")
def test_self_stressed_two_sided_design_at_slow_spin():
    # design25 of the self-stressed corpus: 11 parallel rods cut within 1 %, m Omega^2 / sum k = 3.4e-9
    # (7 of its 32 two-sided designs fail so; its tension-only ones all solve).
    case = corpus(26, seed=7, self_stressed=True)[25]
    assert not case.tension_only
    solve_and_check(case)


def ring(n, radius, x):
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([np.full(n, x), radius * np.cos(ang), radius * np.sin(ang)])


def steel(fig3, Omega):
    """Three steel cables, AE = 1.57e7 N, l0 = 100 m (issue 7's first failure)."""
    return Case(name="steel", body1=fig3.body1, body2=fig3.body2, a=ring(3, 3.0, 10.0), b=ring(3, 3.0, -10.0),
                AE=np.full(3, 1.57e7), l0=np.full(3, 100.0), Omega=Omega)


@pytest.mark.parametrize("Omega", [0.003, 0.02])
def test_regression_slow_spin_stiff_cables(fig3, Omega):
    # Was: "did not converge in 30 Newton iterations", residual stuck at 4.7e-10 against 1e-12.
    case = steel(fig3, Omega)
    e = solve_and_check(case)
    # Symmetric design: angles 0 and N k (x + d - l0) = m Omega^2 x exactly, d = b_x - a_x = -20 m.
    k, d = case.k[0], -20.0
    assert np.abs(np.r_[e.phi, e.theta]).max() == 0.0
    assert e.R[0] == pytest.approx(3 * k * (100.0 - d) / (3 * k - case.m * Omega**2), rel=1e-13)


@pytest.mark.parametrize("strain", [1e-6, 1e-8, 1e-10])
def test_regression_symmetric_family_at_tiny_strain(fig3, strain):
    # Was: failing once m Omega^2 / k fell below ~1e-6 although angles 0 solve it exactly.
    base = steel(fig3, 0.01)
    case = dataclasses.replace(base, Omega=float(np.sqrt(strain * np.sum(base.k) / base.m)))
    e = solve_and_check(case)
    assert e.iterations == 0 and e.continuation_steps == 0


def twisted(fig3, n=8, twist=0.3):
    """Body 2's attachment pattern turned by ``twist`` about x (issue 7's second failure)."""
    b = (expm_skew([twist, 0.0, 0.0]) @ ring(n, 3.0, 0.0).T).T + [fig3.b[0, 0], 0, 0]
    return Case(name=f"twist{twist}", body1=fig3.body1, body2=fig3.body2, a=ring(n, 3.0, fig3.a[0, 0]), b=b,
                AE=np.full(n, fig3.AE[0] * 4 / n), l0=np.full(n, fig3.l0[0]), Omega=fig3.Omega)


def test_regression_twisted_layouts_stay_on_the_design_branch(fig3):
    # Was: crawling Newton, or another equilibrium (bodies turned the other way). The design
    # branch: the bodies untwist partly, by an amount that grows monotonically with the twist.
    rolls = []
    for tw in (0.3, 1.0, 2.0):
        e = solve_and_check(twisted(fig3, twist=tw))
        assert e.phi[0] > 0 > e.theta[0] and e.phi[0] == pytest.approx(-e.theta[0], rel=1e-6)
        assert e.phi[0] - e.theta[0] < tw                       # partly untwisted, never past it
        rolls.append(e.phi[0])
    assert rolls == sorted(rolls)


def test_regression_another_equilibrium_is_reported_not_returned_silently(fig3):
    # From the design orientation Newton reaches a branch with the bodies turned the other way
    # for a 2 rad twist on a 10 m ring; the solver returns the design branch and says so.
    case = dataclasses.replace(twisted(fig3, n=4, twist=2.0), a=ring(4, 10.0, fig3.a[0, 0]),
                               b=(expm_skew([2.0, 0, 0]) @ ring(4, 10.0, 0.0).T).T + [fig3.b[0, 0], 0, 0])
    e = solve_and_check(case)
    assert e.phi[0] > 0.5 and e.continuation_steps > 0
    assert any("reached another equilibrium" in n for n in e.notes), e.notes


def test_unequal_bodies_with_full_inertia_tensors():
    # Mass ratio 100, products of inertia and converging cables: the bodies tilt, and the
    # nonlinear model (reduced mass m = m1 m2 / (m1 + m2), eq 8) agrees it is at rest.
    from conftest import rotated_inertia
    b1 = Body(1e6, rotated_inertia([4e7, 5e7, 8e7], [0.1, -0.2, 0.1]))
    b2 = Body(1e4, rotated_inertia([2e4, 3e4, 4e4], [-0.2, 0.1, 0.25]))
    case = Case(name="unequal", body1=b1, body2=b2, a=ring(4, 5.0, 10.0), b=ring(4, 2.0, -1.0),
                AE=np.full(4, 1e6), l0=np.full(4, 60.0), Omega=0.2)
    e = solve_and_check(case)
    assert np.abs(np.r_[e.phi, e.theta]).max() > 1e-3
