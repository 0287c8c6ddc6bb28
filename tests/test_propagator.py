"""The propagator: natural steps with dense output, inputs, failures, save/restore, tolerances."""

import numpy as np
import pytest

from cablestation import InputError, SimulationError, coords, propagator, responses
from cablestation import equilibrium as eqm
from cablestation.case import Case
from cablestation.core import kernel
from cablestation.nonlinear import SLICES, Model


def start(case, scenario="case1"):
    e = eqm.solve(case)
    q0, qdot0 = responses.initial_q(e, case.scenario(scenario))
    y0 = coords.state_from_q(e, case.Omega, q0, qdot0)
    return e, y0, propagator.tolerance_scale(case, e, y0)


def test_sampling_does_not_change_the_trajectory(fig3):
    # The solver steps at its own size whatever times are asked for, so 1 ms communication
    # points and a free run with 1 s outputs read the same steps' interpolants.
    e, y0, scale = start(fig3, "case2")
    free = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale)
    Y = free.run(np.arange(0.0, 21.0, 1.0))
    fine = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale)
    for t in np.arange(1, 20001) * 1e-3:
        y = fine.advance(t)
        if abs(t - round(t)) < 1e-12:
            np.testing.assert_allclose(y, Y[int(round(t))], rtol=0, atol=1e-13)
    assert fine.events == free.events > 0
    assert fine.nfev == free.nfev


def test_advance_rejects_going_back_and_lands_on_each_point(fig3):
    e, y0, scale = start(fig3)
    prop = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale)
    y = prop.advance(1.5)
    assert prop.t == 1.5 and np.array_equal(prop.advance(1.5), y)
    with pytest.raises(SimulationError, match=r"cannot go back in time: asked for t = 1.2 s, the state is at t = 1.5"):
        prop.advance(1.2)


class FailsAfter(Model):
    """The model, with a right-hand side that becomes non-finite after t_fail."""

    def __init__(self, case, t_fail):
        super().__init__(case)
        self.t_fail = t_fail

    def rhs(self, t, y):
        return super().rhs(t, y) * (np.nan if t > self.t_fail else 1.0)


def test_a_failed_advance_leaves_the_last_good_point(fig3):
    e, y0, scale = start(fig3)
    good = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale)
    y12 = good.run([0.0, 1.2])[-1]
    prop = propagator.Propagator(FailsAfter(fig3, 1.5), 0.0, y0, 1e-10, scale)
    np.testing.assert_allclose(prop.advance(1.2), y12, rtol=0, atol=1e-14)
    with pytest.raises(SimulationError, match="integration failed"):
        prop.advance(3.0)
    assert prop.t == 1.2
    np.testing.assert_allclose(prop.y, y12, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(prop.advance(1.2), prop.y)


def test_save_and_restore_continue_bit_for_bit(fig3):
    e, y0, scale = start(fig3, "case2")
    prop = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale)
    prop.advance(7.3)
    saved = prop.save()
    prop.set_input([1.0, 0.0, 0.0], [0.0, -2.0, 0.0])
    a = prop.run(np.linspace(7.3, 30.0, 50))
    prop.restore(saved)
    assert prop.t == 7.3
    prop.set_input([1.0, 0.0, 0.0], [0.0, -2.0, 0.0])
    b = prop.run(np.linspace(7.3, 30.0, 50))
    np.testing.assert_array_equal(a, b)


def test_set_input_checks_and_restarts_only_on_change(fig3):
    e, y0, scale = start(fig3)
    prop = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale)
    prop.advance(1.0)
    nfev = prop.nfev
    prop.set_input([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    prop.advance(1.01)
    assert prop.nfev == nfev                          # unchanged input: the same step's interpolant
    y = prop.y.copy()
    prop.set_input([0.0, 0.0, 5.0], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(prop.y, y)          # new input: a restart at the current point ...
    prop.advance(1.011)
    assert prop.nfev > nfev                           # ... whose first step costs new evaluations
    with pytest.raises(InputError, match="inputs T1, T2: expected two finite 3-vectors"):
        prop.set_input([np.nan, 0.0, 0.0], [0.0, 0.0, 0.0])


def test_rtol_means_what_it_reads_over_3000_s(fig3):
    # Issue 9: at rtol 1e-10, Case I's separation over 3000 s within 1e-8 m of a 1e-13 run
    # (the scaling of Rdot by Omega |R| left it at 8.2e-7 m).
    e, y0, scale = start(fig3)
    t = np.arange(0.0, 3000.5, 0.5)
    sep = {}
    for rtol in (1e-10, 1e-13):
        Y = propagator.Propagator(Model(fig3), 0.0, y0, rtol, scale).run(t)
        sep[rtol] = np.linalg.norm(Y[:, SLICES.R], axis=1)
    assert np.abs(sep[1e-10] - sep[1e-13]).max() <= 1e-8


def test_slack_kinks_cost_no_accuracy(fig3):
    # Issue 9: Case II over 300 s (123 slack kinks) in <= 15,000 evaluations of the RHS (a cap
    # on the cost, as scipy's tests cap nfev), at the accuracy the kink handling had before
    # (separation within 1.58e-8 m of an rtol 1e-13 run with 18,123 evaluations; bound 2e-8 m),
    # with every kink crossed, and not far from the same run with two-sided cables (12,674).
    e, y0, scale = start(fig3, "case2")
    t = np.arange(0.0, 300.05, 0.1)
    sep, props = {}, {}
    for rtol in (1e-10, 1e-13):
        props[rtol] = propagator.Propagator(Model(fig3), 0.0, y0, rtol, scale)
        sep[rtol] = np.linalg.norm(props[rtol].run(t)[:, SLICES.R], axis=1)
    assert props[1e-10].events == props[1e-13].events > 100
    assert props[1e-10].nfev <= 15000
    assert np.abs(sep[1e-10] - sep[1e-13]).max() <= 2e-8


@pytest.mark.parametrize("damping, bound", [(0.0, 2e-9), (40.0, 2e-8)])
def test_many_slack_cables_cost_no_accuracy(fig3, damping, bound):
    # A generated design beyond fig3: 12 cables of staggered lengths and stiffnesses round a
    # ring, started 2 m off, over 40 s (~100 kinks, several cables slack at once; with damping
    # the tension jumps at each kink). Bounds: the separation error against an rtol 1e-13 run
    # that the kink handling before issue 9's last changes had at rtol 1e-10 (1.33e-9 m and
    # 1.52e-8 m, measured), rounded up.
    from dataclasses import replace
    n = 12
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False) + 0.1
    ring = 3.0 * np.column_stack([np.zeros(n), np.cos(ang), np.sin(ang)])
    case = replace(fig3, name="ring12", a=ring + [fig3.a[0, 0], 0, 0], b=ring + [fig3.b[0, 0], 0, 0],
                   AE=np.full(n, fig3.AE[0] * 4 / n) * np.linspace(0.8, 1.2, n),
                   l0=np.full(n, fig3.l0[0]) * (1 + 1e-3 * np.sin(3 * ang)), damping=np.full(n, damping),
                   scenarios={})
    e = eqm.solve(case)
    y0 = coords.state_from_q(e, case.Omega, np.r_[0.01, -0.02, 0.01, -2.0, 1.0, 0.5, 0.0, 0.01, 0.0], np.full(9, 1e-3))
    scale = propagator.tolerance_scale(case, e, y0)
    t = np.linspace(0.0, 40.0, 401)
    runs = {rtol: propagator.Propagator(Model(case), 0.0, y0, rtol, scale) for rtol in (1e-10, 1e-13)}
    sep = {rtol: np.linalg.norm(p.run(t)[:, SLICES.R], axis=1) for rtol, p in runs.items()}
    assert runs[1e-10].events == runs[1e-13].events > 90
    assert np.abs(sep[1e-10] - sep[1e-13]).max() <= bound


def test_tolerance_scale_follows_the_perturbation(fig3):
    e, y0, scale = start(fig3)
    S = SLICES
    # Case I: R starts 0.08 m off R_e at rest; the rates are 0.1 deg/s = 1.745e-3 rad/s.
    assert scale[S.R][0] == pytest.approx(abs(fig3.scenario("case1").separation - e.separation), rel=1e-12)
    assert scale[S.omega1][0] == pytest.approx(np.linalg.norm(np.deg2rad([0.1, 0.1, 0.1])), rel=1e-9)
    # Rdot: amplitude times the axial frequency, not Omega |R| = 6.1 m/s
    assert scale[S.Rdot][0] < 0.1 < fig3.Omega * e.separation


def test_the_tableau_is_scipys():
    # kernel.py reads its coefficients from dop853.json; they must be scipy's, bit for bit
    from scipy.integrate._ivp import dop853_coefficients as scipy_tableau

    for name in ("C", "A", "B", "E3", "E5"):
        np.testing.assert_array_equal(getattr(kernel, name), getattr(scipy_tableau, name), err_msg=name)
    np.testing.assert_array_equal(kernel.D_COEF, scipy_tableau.D)


def test_the_dop853_port_takes_scipys_steps(fig3):
    # kernel.py ports scipy's DOP853: on a smooth run (two-sided cables) it takes the same steps
    # as scipy's solver. Its sums run in another order than BLAS's, and the error estimate (a
    # small difference of large stage sums) turns that rounding into step sizes that differ by
    # ~1e-8 after 127 steps; the states differ by a few 1e-15, under 10 % of each
    # component's tolerance.
    from scipy.integrate import DOP853

    two_sided = Case(**{**fig3.__dict__, "tension_only": False})
    e, y0, scale = start(fig3)
    prop = propagator.Propagator(Model(two_sided), 0.0, y0, 1e-10, scale, compiled=False)
    rtol = float(prop.atol[0] / np.asarray(scale)[0])         # per component: atol = rtol x scale
    solver = DOP853(Model(two_sided).rhs, 0.0, y0, np.inf, rtol=rtol, atol=prop.atol)
    times = []
    while solver.t < 50.0:
        solver.step()
        times.append(solver.t)
    t = 0.5 * (times[-2] + times[-1])                       # inside the last step
    y = prop.advance(t)
    assert prop.nfev == solver.nfev + 3 * len(times)          # 12 per step, 3 per interpolant
    ref = solver.dense_output()(t)
    tol = prop.atol + rtol * np.abs(ref)                      # each component's tolerance
    assert np.max(np.abs(y - ref) / tol) <= 0.1
