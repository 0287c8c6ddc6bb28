"""Stability and parameter studies, checked against the nonlinear model."""

import dataclasses

import numpy as np
import pytest

from cablestation import coords, linear, propagator, studies
from cablestation import equilibrium as eqm
from cablestation.case import Body
from cablestation.nonlinear import Model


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


def test_campbell_marks_the_unstable_range(fig3):
    case = intermediate_axis_case(fig3)
    result = studies.campbell(case, np.linspace(0.05, 0.3, 6))
    assert result.unstable.all() and np.all(result.growth > 0)
    stable = studies.campbell(fig3, np.linspace(0.05, 0.3, 6))
    assert not stable.unstable.any()
    assert np.all(np.abs(stable.growth) < 1e-6)
    # Frequencies at the nominal rate match the linear model's own modes.
    at_nominal = studies.campbell(fig3, [fig3.Omega])
    assert np.allclose(at_nominal.frequencies[0], linear.linearize(fig3).modes().frequencies, rtol=1e-10)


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
    assert f1 == pytest.approx(0.099, abs=0.001) and d1 < 0.05


def test_mode_descriptions(fig3):
    lm = linear.linearize(fig3)
    _, rows = studies.mode_table(lm)
    assert rows[-1][2].startswith("axial stretch (r1")
    assert "anti-phase" in rows[2][2] and "in phase" in rows[0][2]
