"""Stability and parameter studies, checked against the nonlinear model."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cablestation import coords, linear, propagator, studies
from cablestation import equilibrium as eqm
from cablestation.case import Body, Scenario
from cablestation.errors import CaseError
from cablestation.nonlinear import Model

from conftest import FT
from conftest import general_case as studies_general_case


def intermediate_axis_case(fig3):
    """fig3 with the station's spin axis z made its intermediate principal axis: unstable."""
    J = np.diag(fig3.body1.inertia)
    return dataclasses.replace(fig3, name="intermediate", body1=Body(fig3.body1.mass, np.diag(J[[0, 2, 1]])))


def test_predicted_instability_grows_at_the_predicted_rate_in_the_nonlinear_model(fig3):
    case = intermediate_axis_case(fig3)
    e = eqm.solve(case)
    lm = linear.linearize(case, e)
    modes = lm.modes()
    assert modes.unstable
    lam, vec = np.linalg.eig(lm.state_space().state_matrix)
    k = np.argmax(lam.real)
    sigma = lam[k].real
    assert abs(lam[k].imag) < 1e-9 and sigma > 0.01        # a divergence (real eigenvalue)
    v = np.real(vec[:, k])
    x0 = 1e-7 * v / np.abs(v[:9]).max()
    t = np.linspace(0.0, 150.0, 151)
    model = Model(case)
    y0 = coords.state_from_q(e, case.Omega, x0[:9], x0[9:])
    prop = propagator.Propagator(model, 0.0, y0, 1e-12, propagator.tolerance_scale(case, e, y0))
    q, _ = coords.q_from_states(e, case.Omega, prop.run(t))
    amp = np.abs(q @ v[:9])                              # projection on the unstable shape
    late = t > 50                                         # after the other modes' transients
    slope = np.polyfit(t[late], np.log(amp[late]), 1)[0]
    assert slope == pytest.approx(sigma, rel=0.02)


def test_spin_sweep_marks_the_unstable_range(fig3):
    case = intermediate_axis_case(fig3)
    result = studies.spin_sweep(case, np.linspace(0.05, 0.3, 6))
    assert result.unstable.all() and np.all(result.growth > 0)
    stable = studies.spin_sweep(fig3, np.linspace(0.05, 0.3, 6))
    assert not stable.unstable.any()
    assert np.all(np.abs(stable.growth) < 1e-6)
    # Frequencies at the nominal rate match the linear model's own modes.
    at_nominal = studies.spin_sweep(fig3, [fig3.Omega])
    assert_allclose(at_nominal.frequencies[0], linear.linearize(fig3).modes().frequencies, rtol=1e-10, atol=0)


def test_spin_sweep_does_not_depend_on_its_direction(fig3):
    # Regression (issue 7): 0.005:0.3:12 failed at 0.005 and was reported as "no equilibrium".
    rates = np.linspace(0.005, 0.3, 12)
    up, down = studies.spin_sweep(fig3, rates), studies.spin_sweep(fig3, rates[::-1])
    assert up.no_equilibrium == up.solver_failed == down.solver_failed == ()
    assert_allclose(up.separation, down.separation[::-1], rtol=1e-10)
    assert_allclose(np.sort(up.frequencies, axis=1), np.sort(down.frequencies[::-1], axis=1), rtol=1e-7)


def test_spin_sweep_follows_modes_by_shape_and_names_them(fig3):
    sweep = studies.spin_sweep(fig3, np.linspace(0.05, 0.3, 11))
    assert all(sweep.names) and len(set(sweep.names)) >= 4
    axial = sweep.names.index(next(n for n in sweep.names if n.startswith("axial stretch")))
    # The axial column stays the axial mode: it starts at the exact low-spin value sqrt(4k/m)
    # (the 3 Omega^2 of the spin frame and the tilt coupling vanish as Omega -> 0).
    w = sweep.frequencies[:, axial]
    assert w[0] == pytest.approx(np.sqrt(4 * fig3.k[0] / fig3.m + 3 * 0.05**2), rel=1e-3)
    checked = 0
    for Om, wk in zip(sweep.spin_rates, w, strict=True):     # where one mode is clearly the r1 mode
        lm = linear.linearize(dataclasses.replace(fig3, Omega=Om))
        modes = lm.modes()
        share = np.abs(modes.shapes) ** 2 * np.diag(lm.M)[:, None]
        share = share[3] / share.sum(axis=0)
        if share.max() > 0.8:
            assert wk == pytest.approx(modes.frequencies[np.argmax(share)], rel=1e-9)
            checked += 1
    assert checked >= 5
    # Columns are not sorted frequencies: somewhere two lines cross.
    assert np.any(np.diff(np.argsort(sweep.frequencies, axis=1), axis=0) != 0)


def test_spin_sweep_tells_no_equilibrium_from_solver_failure(fig3):
    limit = eqm.centrifugal_limit(fig3)
    sweep = studies.spin_sweep(fig3, [0.5 * limit, 1.1 * limit])
    assert sweep.no_equilibrium == (1.1 * limit,) and sweep.solver_failed == ()
    failing = studies.spin_sweep(studies_general_case(), [0.1], max_iter=1)
    assert failing.solver_failed == (0.1,) and failing.no_equilibrium == ()


def test_zero_eigenvalues_are_described_by_their_null_vectors(fig3):
    # Regression (issue 7): with Iyy = Izz four zero eigenvalues were all called the turn about z;
    # two are the common roll about the tether line (no dynamic torque resists it).
    J = np.diag(fig3.body1.inertia).copy()
    J[1] = J[2]
    case = dataclasses.replace(fig3, body1=Body(fig3.body1.mass, np.diag(J)), body2=Body(fig3.body2.mass, np.diag(J)))
    lm = linear.linearize(case)
    modes = lm.modes()
    assert modes.rigid_count == 4 and modes.null_vectors.shape == (9, 2)
    assert studies.describe_null_vectors(lm, modes) == ["the rigid turn of the whole system about z",
                                                        "the common roll of both bodies about the tether line"]
    assert studies.describe_null_vectors(linear.linearize(fig3)) == ["the rigid turn of the whole system about z"]


def test_validity_refuses_a_scenario_without_motion(fig3):
    still = dataclasses.replace(fig3, scenarios={"still": Scenario(dq=np.zeros(9), rates=np.zeros(9))})
    with pytest.raises(CaseError, match="scenario.still: no motion to sweep"):
        studies.validity_map(still)
    with pytest.raises(CaseError, match="has no scenarios"):
        studies.validity_map(dataclasses.replace(fig3, scenarios={}))


def test_validity_map_errors_grow_with_amplitude(fig3):
    vm = studies.validity_map(fig3, t_end=300.0, dt=1.0, scales=(0.1, 1.0, 10.0), fractions=(-1.0, 0.1),
                              marks=("case1", "case2"))
    # The neglected terms are quadratic: the relative error grows about linearly with amplitude.
    assert vm.angular_error[0] < vm.angular_error[1] < vm.angular_error[2]
    assert 5 < vm.angular_error[1] / vm.angular_error[0] < 20
    # Case II (cables starting unstretched) lies far outside the linear range, Case I inside.
    f2, d2, _ = vm.marks["case2"]
    f1, d1, _ = vm.marks["case1"]
    assert f2 == pytest.approx(-1.0) and d2 > 0.5
    # Case I starts at 190.95 ft (paper, Fig. 4) and the cables are unstretched at 188 ft (Fig. 5):
    # f = (190.95 ft - R_e) / (R_e - 188 ft).
    Re = eqm.solve(fig3).separation
    assert f1 == pytest.approx((190.95 * FT - Re) / (Re - 188 * FT), rel=1e-9) and d1 < 0.05


def test_mode_descriptions(fig3):
    lm = linear.linearize(fig3)
    _, rows = studies.mode_table(lm)
    assert rows[-1][2].startswith("axial stretch (r1")
    assert "anti-phase" in rows[2][2] and "in phase" in rows[0][2]
