"""Heavy cables (issue 21, docs/cables.md) on the integration kernel: the compiled RHS and gaps
against nonlinear.Model, both paths of the propagator against each other, state_outputs, and a
heavy case's invariants through responses.simulate_nonlinear."""

from dataclasses import replace

import numpy as np
import pytest

from cablestation import coords, propagator, responses
from cablestation import equilibrium as eqm
from cablestation.case import Orbit
from cablestation.core import kernel
from cablestation.nonlinear import SLICES, Model, node_slices

from conftest import general_case

numba = pytest.importorskip("numba", reason="the compiled path needs numba (pip install 'cablestation[fast]')")


def heavy(case, mass, segments, damping=None, **kw):
    return replace(case, cable_mass=np.asarray(mass, float), segments=np.asarray(segments), declared=None,
                   damping=case.damping if damping is None else np.asarray(damping, float), **kw)


def ring(base, n, rng):
    """fig3's bodies with n cables round a ring of radius 3 m, random masses (some massless),
    segments and damping."""
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False) + 0.1
    pts = 3.0 * np.column_stack([np.zeros(n), np.cos(ang), np.sin(ang)])
    mass = rng.uniform(0.3, 4.0, n) * (rng.random(n) < 0.7)
    return replace(base, name=f"ring{n}", a=pts + [base.a[0, 0], 0, 0], b=pts + [base.b[0, 0], 0, 0],
                   AE=np.full(n, base.AE[0] * 4 / n) * rng.uniform(0.8, 1.2, n), scenarios={},
                   l0=np.full(n, base.l0[0]) * (1 + 1e-3 * np.sin(3 * ang)), cable_mass=mass,
                   segments=rng.integers(2, 13, n), damping=rng.uniform(0, 80, n) * (rng.random(n) < 0.5),
                   declared=None)


def designs(fig3):
    """The heavy designs of these tests: (name, case, orbit)."""
    rng = np.random.default_rng(21)
    return [("fig3-1kg-20", heavy(fig3, np.full(4, 1.0), np.full(4, 20)), None),
            ("fig3-mixed-damped", heavy(fig3, [1.0, 0.0, 2.0, 1.0], [20, 5, 7, 3], [100.0, 0.0, 50.0, 20.0]), None),
            ("general-orbit-damped", heavy(general_case(), [5.0, 3.0, 0.0, 8.0], [4, 6, 1, 10], [200.0, 0, 0, 50]),
             Orbit(rate=0.0011, tilt=0.3, anomaly=0.2)),
            ("ring3", ring(fig3, 3, rng), None), ("ring7-orbit", ring(fig3, 7, rng), Orbit(rate=0.002, tilt=-0.4))]


NAMES = ["fig3-1kg-20", "fig3-mixed-damped", "general-orbit-damped", "ring3", "ring7-orbit"]


def design(fig3, name):
    return {n: (c, o) for n, c, o in designs(fig3)}[name]


def row_scales(model):
    """Each RHS row's size of its terms: an ulp of a segment's length moves its tension by
    AE eps (tension = AE strain), so the rounding of a row is ~ eps AE / (the mass or inertia the
    row divides by), however small the row's value (a node's pull is a difference of two
    near-equal segment forces). Quaternion rows: |ω|."""
    case, ch = model.case, model.chains
    AE = case.AE.sum()
    arm = np.max(np.linalg.norm(np.vstack([case.a, case.b]), axis=1))
    s = np.empty(model.size)
    s[SLICES.quat1] = s[SLICES.quat2] = abs(case.Omega)
    s[SLICES.omega1] = AE * arm / np.linalg.eigvalsh(model.I1).min()
    s[SLICES.omega2] = AE * arm / np.linalg.eigvalsh(model.I2).min()
    s[SLICES.R] = s[SLICES.Rdot] = AE / min(ch.m1, ch.m2)
    X, V = node_slices(ch.n)
    s[X] = 1.0
    s[V] = np.repeat(case.AE[ch.node_cable] / ch.mu, 3)
    return s


def states_around(case, e, rng, n=25):
    """States about the heavy equilibrium: bodies and nodes displaced and moving (some segments
    slack where the case is tension-only)."""
    nodes = len(e.nodes)
    for _ in range(n):
        q = np.r_[rng.normal(size=3) * 0.02, rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.02,
                  rng.normal(size=3 * nodes) * 0.05]
        qdot = np.r_[rng.normal(size=9) * 0.01, rng.normal(size=3 * nodes) * 0.2]
        yield coords.state_from_q(e, case.Omega, q, qdot)


@pytest.mark.parametrize("winches", [False, True])
@pytest.mark.parametrize("name", NAMES)
def test_numba_rhs_and_gaps_equal_the_model_with_heavy_cables(fig3, name, winches):
    case, orbit = design(fig3, name)
    e = eqm.solve(case)
    model = Model(case, orbit=orbit)
    rng = np.random.default_rng(5)
    t = 0.0
    if winches:                       # paying out and in, cable 2 cut (its first segment freed)
        t = 7.5
        alive = np.ones(case.N, bool)
        alive[1] = False
        model.set_cables(3.0, case.l0 * (1 + 0.01 * rng.normal(size=case.N)), 0.05 * rng.normal(size=case.N), alive)
    model.set_torques([1.0, -2.0, 3.0], [0.5, 0.0, -4.0])
    p = propagator.Propagator(model, 0.0, coords.state_from_q(e, case.Omega, np.zeros(9), np.zeros(9)), 1e-9,
                              np.ones(model.size), compiled=True)
    k, P = p._k, p._P
    assert kernel.segments_count(P) == model.chains.S
    scale = row_scales(model)
    slack = 0
    for y in states_around(case, e, rng):
        ref = model.rhs(t, y)
        got = k.rhs(t, y, P)
        assert got.shape == ref.shape == (20 + 6 * model.chains.n,)
        # measured up to 2e-15 of the row scales: the numpy model sums in other orders (BLAS)
        np.testing.assert_array_less(np.abs(got - ref) / scale, 1e-14)
        L, _, _, _, seg = model._segment_quantities(y[None], model._cab(1, model.cables_at(t)))
        np.testing.assert_allclose(k.gaps(t, y, P), np.where(seg.alive[0], L[0] - seg.l0[0], 1.0), rtol=0,
                                   atol=1e-13 * case.l0.max())
        slack += np.sum(model.segment_tensions(y[None], model.cables_at(t))[0] == 0.0)
    if winches:
        assert k.gaps(t, y, P)[model.chains.first.nonzero()[0][1]] == 1.0       # the cut segment
    assert slack > 0 or not case.tension_only


def test_a_massless_case_keeps_the_old_parameters_and_gives_the_same_bits(fig3):
    # The chain block comes after the old offsets: a massless case's P starts with the numbers
    # it always had, and its RHS is the paper's, to the bit (test_compiled holds that to Model).
    m = Model(fig3)
    old = kernel.params(m.Omega, m.m, m.tension_only, m.damped, m.I1, m.I2, m.T_ext, m.a, m.b, m.AE, m.l0, m.c,
                        m.l0dot, m.alive, m.t_ref)
    new = kernel.params(m.Omega, m.m, m.tension_only, m.damped, m.I1, m.I2, m.T_ext, m.a, m.b, m.AE, m.l0, m.c,
                        m.l0dot, m.alive, m.t_ref, chain=propagator.chain_params(m))
    n = kernel.P_CAB + kernel.CAB * fig3.N
    np.testing.assert_array_equal(old[:n], new[:n])
    assert new[n + kernel.CH_NODES] == 0.0 and len(new) == kernel.params_size(fig3.N)
    e = eqm.solve(fig3)
    y = coords.state_from_q(e, fig3.Omega, np.full(9, 0.01), np.full(9, 1e-3))
    np.testing.assert_array_equal(kernel.rhs_numba(0.0, y, new), m.rhs(0.0, y))


def start(case, orbit=None, dq=None, rates=None):
    e = eqm.solve(case)
    q0 = np.r_[0.0, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0] if dq is None else dq
    qd = np.r_[0.01, 0.01, 0.01, 0.0, 0.0, 0.0, -0.01, -0.01, -0.01] * abs(case.Omega) if rates is None else rates
    y0 = coords.state_from_q(e, case.Omega, q0, qd)
    return e, y0, propagator.tolerance_scale(case, e, y0), Model(case, orbit=orbit)


def close(a, b, rel):
    """|a - b| within rel of each component's largest size over the run."""
    size = np.maximum(np.abs(a).max(axis=0), np.abs(b).max(axis=0))
    return float((np.abs(a - b) / size).max())


@pytest.mark.parametrize("name, t_end", [("fig3-1kg-20", 0.3), ("fig3-mixed-damped", 0.05),
                                         ("general-orbit-damped", 0.2), ("ring3", 0.5), ("ring7-orbit", 0.3)])
def test_both_paths_agree_on_short_heavy_runs(fig3, name, t_end):
    # The numpy path (Model.rhs) and the compiled one (rhs_numba) differ in the RHS's last bits
    # (summation order), so they need not take the same steps; they must agree to the accuracy
    # asked for, rtol (|y| + scale) per component (a node's velocity can stay near 0, where a
    # relative difference says nothing). Damped heavy cables are very stiff (c_i M_i / μ_i):
    # their runs are short.
    case, orbit = design(fig3, name)
    e, y0, scale, model = start(case, orbit)
    rtol = 1e-9
    a = propagator.Propagator(model, 0.0, y0, rtol, scale, compiled=False)
    b = propagator.Propagator(Model(case, orbit=orbit), 0.0, y0, rtol, scale, compiled=True)
    t = np.linspace(0.0, t_end, 4)
    Ya, Yb = a.run(t), b.run(t)
    assert b.compiled and not a.compiled
    assert abs(a.nfev - b.nfev) <= 0.02 * a.nfev
    apart = float((np.abs(Ya - Yb) / (rtol * (np.abs(Yb) + scale))).max())
    # measured 1.2 on fig3-1kg-20 (each path 22 from a run at rtol 1e-13: the global error of
    # the chains' fast modes), 6.1 on fig3-mixed-damped; an RHS wrong in any term gives ~1/rtol
    assert apart <= 10.0, apart


def test_state_outputs_give_the_tension_at_body_1s_end(fig3):
    case, orbit = design(fig3, "fig3-mixed-damped")
    e = eqm.solve(case)
    model = Model(case)
    E = kernel.equilibrium_params(e.A, e.B, e.R)
    Y = np.array(list(states_around(case, e, np.random.default_rng(8), 10)))
    r = responses.nonlinear_outputs(model, e, np.zeros(len(Y)), Y, invariants=False)
    want = np.column_stack([r.q[:, :9], r.qdot[:, :9], r.separation, r.omega1, r.omega2, r.tensions])
    assert np.any(r.tensions != model.end_tensions(Y))         # the two ends differ: the right one is read
    scale = np.abs(want).max(axis=0) + 1e-300
    for compiled in (False, True):
        p = propagator.Propagator(model, 0.0, Y[0], 1e-10, np.ones(model.size), compiled=compiled)
        got = np.empty_like(want)
        for i, y in enumerate(Y):
            p.restart(0.0, y)
            p.state_outputs(E, got[i])
        np.testing.assert_array_less(np.abs(got - want) / scale, 1e-12)


def test_a_heavy_case1_conserves_energy_and_momentum(fig3):
    # responses.simulate_nonlinear on fig3 with 1 kg cables of 20 segments, Case I's initial
    # condition (9 numbers: the nodes start where the equilibrium puts them, at rest).
    case = heavy(fig3, np.full(4, 1.0), np.full(4, 20))
    e = eqm.solve(case)
    q0, qd0 = responses.initial_q(e, case.scenario("case1"))
    t = responses.time_grid(10.0, 0.5)
    r = responses.simulate_nonlinear(case, e, q0, qd0, t, rtol=1e-10)
    n = len(e.nodes)
    assert r.states.shape == (len(t), 20 + 6 * n)
    np.testing.assert_array_equal(r.states[0, node_slices(n)[0]], np.ravel(e.nodes))
    assert np.all(r.states[0, node_slices(n)[1]] == 0.0)
    assert np.all(r.tensions > 0)
    # the nodes moved: the kick reached the cables
    assert np.abs(r.states[:, node_slices(n)[1]]).max() > 1e-3
    dE = np.abs(r.energy - r.energy[0]).max() / r.energy[0]
    dH = np.abs(r.H - r.H[0]).max() / np.linalg.norm(r.H[0])
    assert dE <= 1e-10 and dH <= 1e-10, (dE, dH)


@pytest.mark.parametrize("compiled", [True, False])
def test_heavy_energy_balance_with_a_winch_paying_out_and_damping(fig3, compiled):
    # dE/dt = P_winch - D (docs/winches.md) for the segments: E(T) - E(0) = ∫ (P_winch - D) dt by
    # Gauss-Legendre on the run's dense output; cables 1 and 3 paid out, 4 reeled in, damped.
    case = heavy(fig3, [1.0, 0.0, 2.0, 1.0], [6, 1, 4, 3], [30.0, 0.0, 10.0, 5.0])
    e, y0, scale, model = start(case)
    rates = np.array([0.02, 0.0, 0.05, -0.03])
    model.set_cables(0.0, case.l0, rates, np.ones(case.N, bool))
    p = propagator.Propagator(model, 0.0, y0, 1e-12, scale, compiled=compiled)
    T, pieces = (0.4, 40) if compiled else (0.1, 10)
    # finer pieces near 0: the kick starts the nodes' damped relative motion, which decays in
    # ~μ_i / (c_i M_i) (ms)
    edges = np.union1d(np.linspace(0.0, T, pieces + 1), np.geomspace(1e-7, T / pieces, 40))
    xg, wg = np.polynomial.legendre.leggauss(8)
    a, b = edges[:-1, None], edges[1:, None]
    tn = (0.5 * (b - a) * xg + 0.5 * (a + b)).ravel()
    wn = (0.5 * (b - a) * wg).ravel()
    Y = p.run(np.r_[0.0, tn, T])
    cab = model.cables_at(np.r_[0.0, tn, T])
    W = float(np.sum(wn * model.winch_power(Y, cab)[1:-1]))
    D = float(np.sum(wn * model.dissipation(Y, cab)[1:-1]))
    E = model.energy(Y, cab)
    assert D > 0 and abs(W) > 0
    assert abs((E[-1] - E[0]) - (W - D)) <= 1e-8 * (abs(W) + D), (E[-1] - E[0], W, D)
    H = model.angular_momentum(np.r_[0.0, tn, T], Y)
    assert np.abs(H - H[0]).max() <= 1e-10 * np.linalg.norm(H[0])


def test_set_input_and_save_restore_with_nodes(fig3):
    # a cut and a winch rate through set_input, then a save and a restore: the same bits after
    case, _ = design(fig3, "ring3")
    e, y0, scale, model = start(case)
    p = propagator.Propagator(model, 0.0, y0, 1e-9, scale, compiled=True)
    p.advance(0.05)
    p.set_input(np.zeros(3), np.zeros(3), np.full(case.N, 0.01), np.r_[True, np.zeros(case.N - 1, bool)])
    assert p.cut[0] and kernel.gaps_numba(p.t, p.y, p._P)[0] == 1.0
    np.testing.assert_allclose(p._kink_tol, np.repeat(1e-9 * p.l0 / model.chains.M, model.chains.M))
    saved = p.save()
    first = p.run(np.linspace(0.05, 0.15, 5))
    p.restore(saved)
    np.testing.assert_array_equal(p.run(np.linspace(0.05, 0.15, 5)), first)
    assert np.all(model.segment_tensions(first, model.cables_at(0.1))[:, 0] == 0.0)     # cable 1's first
