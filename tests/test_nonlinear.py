import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cablestation import SimulationError, coords, propagator, responses
from cablestation import equilibrium as eqm
from cablestation.case import Q_R
from cablestation.nonlinear import SLICES, Model

from conftest import general_case


def run(case, q0, qdot0, t_end=600.0, dt=1.0, rtol=1e-12):
    e = eqm.solve(case)
    return e, responses.simulate_nonlinear(case, e, q0, qdot0, responses.time_grid(t_end, dt), rtol=rtol)


def drift(x):
    x = np.atleast_2d(x.T).T
    return np.abs(x - x[0]).max() / np.linalg.norm(x[0])


@pytest.mark.parametrize("scenario", ["case1", "case2"])
def test_fig3_conserves_energy_and_angular_momentum(fig3, scenario):
    # Case II starts with the cables at l0 and lets them go slack: energy is still conserved,
    # which checks the handling of the kink at l = l0 too.
    e = eqm.solve(fig3)
    q0, qdot0 = responses.initial_q(e, fig3.scenario(scenario))
    _, r = run(fig3, q0, qdot0)
    assert drift(r.energy) < 1e-9
    assert drift(r.H) < 1e-9
    if scenario == "case2":
        assert (r.tensions == 0).any()          # the cables really went slack


def test_general_case_conserves_energy_and_angular_momentum():
    case = general_case()
    q0 = np.array([0.01, -0.02, 0.005, 0.1, -0.05, 0.08, -0.01, 0.015, 0.02])
    qdot0 = np.array([0.002, -0.001, 0.001, 0.01, 0.02, -0.01, -0.002, 0.001, 0.0])
    _, r = run(case, q0, qdot0)
    assert drift(r.energy) < 1e-9 and drift(r.H) < 1e-9
    assert np.abs(r.q[:, Q_R]).max() > 0.05                 # it really moved


def test_equilibrium_is_a_steady_state_of_the_nonlinear_model():
    case = general_case()
    e, r = run(case, np.zeros(9), np.zeros(9), t_end=100.0, rtol=1e-12)
    assert np.abs(r.q[:, [0, 1, 3, 5, 6, 7]]).max() < 1e-8
    # phi3, r2, theta3 may drift only by the rigid turn about z, which is not excited here
    assert np.abs(r.q).max() < 1e-7


def test_results_do_not_depend_on_cable_order(fig3):
    e = eqm.solve(fig3)
    q0, qdot0 = responses.initial_q(e, fig3.scenario("case1"))
    order = [2, 0, 3, 1]
    shuffled = dataclasses.replace(fig3, a=fig3.a[order], b=fig3.b[order], AE=fig3.AE[order],
                                   l0=fig3.l0[order], damping=fig3.damping[order])
    _, r1 = run(fig3, q0, qdot0, t_end=100.0, rtol=1e-11)
    _, r2 = run(shuffled, q0, qdot0, t_end=100.0, rtol=1e-11)
    assert_allclose(r2.q, r1.q, atol=1e-8)
    assert_allclose(r2.tensions, r1.tensions[:, order], rtol=1e-6)


def test_results_do_not_depend_on_turning_the_layout_about_the_spin_axis():
    case = general_case()
    e = eqm.solve(case)
    q0 = np.array([0.01, -0.02, 0.005, 0.1, -0.05, 0.08, -0.01, 0.015, 0.02])
    qdot0 = np.array([0.002, -0.001, 0.001, 0.01, 0.02, -0.01, -0.002, 0.001, 0.0])
    y0 = coords.state_from_q(e, case.Omega, q0, qdot0)
    c, s = np.cos(1.1), np.sin(1.1)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    from cablestation.rotations import A_to_quat, quat_to_A
    y1 = y0.copy()
    for quat in (SLICES.quat1, SLICES.quat2):
        y1[quat] = A_to_quat(quat_to_A(y0[quat]) @ Rz.T)
    y1[SLICES.R], y1[SLICES.Rdot] = Rz @ y0[SLICES.R], Rz @ y0[SLICES.Rdot]
    t = responses.time_grid(100.0, 1.0)
    out = []
    # One atol for both: the turn is a symmetry, not a perturbation, and the scale is the same
    # for every component of R, Ṙ, ω and the quaternions, so it is invariant under the turn.
    scale = propagator.tolerance_scale(case, e, y0)
    for y in (y0, y1):
        model = Model(case)
        Y = propagator.Propagator(model, 0.0, y, 1e-11, scale).run(t)
        out.append(responses.nonlinear_outputs(model, e, t, Y))
    assert_allclose(out[1].separation, out[0].separation, rtol=1e-9)
    assert_allclose(out[1].omega1, out[0].omega1, atol=1e-9)
    assert_allclose(out[1].tensions, out[0].tensions, rtol=1e-7)
    assert_allclose(out[1].energy, out[0].energy, rtol=1e-10)


def test_accuracy_improves_with_tolerance_through_slack_phases(fig3):
    # Case II, pulled 0.5 m shorter still: the cables go slack and taut many times in 40 s.
    e = eqm.solve(fig3)
    q0, qdot0 = responses.initial_q(e, fig3.scenario("case2"))
    q0[3] -= 0.5
    y0 = coords.state_from_q(e, fig3.Omega, q0, qdot0)
    t = np.linspace(0, 40, 81)
    runs = {}
    for rtol in (1e-9, 1e-11, 1e-13):
        prop = propagator.Propagator(Model(fig3), 0.0, y0, rtol, propagator.tolerance_scale(fig3, e, y0))
        runs[rtol] = prop.run(t)
        assert prop.events > 10
    err9 = np.abs(runs[1e-9] - runs[1e-13]).max()
    err11 = np.abs(runs[1e-11] - runs[1e-13]).max()
    assert err11 < err9 / 10 and err11 < 1e-7


def test_damping_dissipates_energy(fig3):
    damped = dataclasses.replace(fig3, damping=np.full(4, 2000.0))
    e = eqm.solve(damped)
    q0, qdot0 = responses.initial_q(e, damped.scenario("case1"))
    _, r = run(damped, q0, qdot0, t_end=200.0)
    dE = np.diff(r.energy)
    assert np.all(dE <= 1e-9 * r.energy[0]) and r.energy[-1] < r.energy[0] - 1.0
    # angular momentum is still conserved: damping is an internal force along each cable
    assert drift(r.H) < 1e-9


def test_bad_tolerance_and_broken_state_raise_clear_errors(fig3):
    e = eqm.solve(fig3)
    from cablestation import InputError
    with pytest.raises(InputError, match="rtol: must be a number between"):
        responses.simulate_nonlinear(fig3, e, np.zeros(9), np.zeros(9), [0.0, 1.0], rtol=float("nan"))
    y = coords.state_from_q(e, fig3.Omega, np.zeros(9), np.zeros(9))
    y[SLICES.R] = np.nan
    with pytest.raises(SimulationError, match="state at t = 0 s: all components must be finite"):
        propagator.Propagator(Model(fig3), 0.0, y, 1e-8, np.ones(20))


@pytest.mark.parametrize("tension_only, damping", [(True, 0.0), (False, 0.0), (True, 3000.0), (False, 3000.0)])
def test_scalar_and_vectorised_right_hand_sides_agree(tension_only, damping):
    # Two formulations of eqs 1-15: cable by cable on floats (few cables) and numpy over all
    # cables (many). States include stretched, slack and shortening cables.
    case = dataclasses.replace(general_case(tension_only), damping=np.full(4, damping))
    e = eqm.solve(case)
    rng = np.random.default_rng(3)
    scalar, vector = Model(case, scalar=True), Model(case, scalar=False)
    scalar.set_torques([1.0, -2.0, 3.0], [0.5, 0.0, -1.0])
    vector.set_torques([1.0, -2.0, 3.0], [0.5, 0.0, -1.0])
    slack_seen = False
    for _ in range(20):
        q = rng.normal(0, 1, 9) * np.r_[0.02, 0.02, 0.02, 0.6, 0.3, 0.3, 0.02, 0.02, 0.02]
        qdot = rng.normal(0, 1, 9) * np.r_[0.01, 0.01, 0.01, 0.1, 0.1, 0.1, 0.01, 0.01, 0.01]
        y = coords.state_from_q(e, case.Omega, q, qdot)
        slack_seen |= bool(np.any(vector.cable_forces(y)[3] == 0))
        ref = vector.rhs(0.0, y)
        assert_allclose(scalar.rhs(0.0, y), ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    assert slack_seen or not tension_only
