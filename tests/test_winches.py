"""Winches and cable cuts (issue 11): the inputs on both paths, save/restore, the energy
balance with the winches' power (docs/winches.md), momentum, cuts, and the case files."""

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_array_equal

from cablestation import CaseError, InputError, SimulationError, Station, coords, propagator, responses
from cablestation import equilibrium as eqm
from cablestation.case import Cut, Scenario, Schedule, Winch
from cablestation.caseio import case_from_dict, load_case
from cablestation.nonlinear import SLICES, Cables, Model

from conftest import cases, general_case


def start(case, scenario="case1"):
    e = eqm.solve(case)
    q0, qdot0 = responses.initial_q(e, case.scenario(scenario))
    y0 = coords.state_from_q(e, case.Omega, q0, qdot0)
    return e, y0, propagator.tolerance_scale(case, e, y0)


def drive(prop, n):
    """Torques, payout rates and a cut changing at communication points; a save at t = 6 s
    and the run continued from a restored copy."""
    out = []
    for k in range(1, 121):
        t = 0.1 * k
        rates = 0.02 * np.sin(np.arange(1, n + 1) * t / 3)
        cut = np.zeros(n, bool)
        cut[0] = t >= 4.0
        prop.set_input([5 * np.sin(t), 0.0, 0.0], [0.0, 0.0, -3.0], rates, cut)
        out.append(prop.advance(t))
        if k == 60:
            saved = json.loads(json.dumps(prop.save()))
    first = np.array(out)
    prop.restore(saved)
    again = np.array([prop.advance(0.1 * k) for k in range(61, 121)])     # inputs held from t = 6 s
    return first, again, prop.nfev, prop.events, prop.l0, prop.cut


@pytest.mark.parametrize("which", ["fig3-case2", "general-slack-damped"])
def test_both_paths_agree_to_the_bit_with_winches_and_a_cut(fig3, which):
    pytest.importorskip("numba", reason="the compiled path needs numba")
    if which == "fig3-case2":
        case, sc = fig3, "case2"
    else:
        from dataclasses import replace
        base = general_case(tension_only=True)
        case = replace(base, damping=np.full(base.N, 300.0),
                       scenarios={"s": Scenario(dq=np.r_[0, 0, 0, -0.3, 0, 0, 0, 0, 0], rates=np.zeros(9))})
        sc = "s"
    e, y0, scale = start(case, sc)
    runs = [drive(propagator.Propagator(Model(case), 0.0, y0, 1e-10, scale, compiled=c), case.N) for c in (False, True)]
    (fa, ra, na, ea, la, ca), (fb, rb, nb, eb, lb, cb) = runs
    assert_array_equal(fa, fb)
    assert_array_equal(ra, rb)
    assert na == nb and ea == eb > 0
    assert_array_equal(la, lb)
    assert ca[0] and cb[0] and not ca[1:].any()


def test_save_restore_carries_the_winch_state_bit_for_bit(fig3):
    e, y0, scale = start(fig3, "case2")
    prop = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale)
    prop.set_input(np.zeros(3), np.zeros(3), [0.01, -0.02, 0.03, 0.0], [False, True, False, False])
    prop.advance(3.7)
    saved = json.loads(json.dumps(prop.save()))
    a = prop.run(np.linspace(3.7, 20.0, 40))
    other = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale)    # fresh inputs: none
    other.restore(saved)
    b = other.run(np.linspace(3.7, 20.0, 40))
    assert_array_equal(a, b)
    assert_array_equal(other.l0, prop.l0)
    # l0 grew linearly from its value at t = 0 (the rate was set there), exactly as written
    assert_array_equal(prop.l0, fig3.l0 + np.array([0.01, -0.02, 0.03, 0.0]) * (20.0 - 0.0))


def test_setting_the_same_rate_again_changes_nothing(fig3):
    e, y0, scale = start(fig3)
    rates = np.full(4, 0.01)
    a = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale)
    a.set_input(np.zeros(3), np.zeros(3), rates)
    Ya = a.run(np.arange(0.0, 10.01, 0.5))
    b = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale)
    Yb = [b.advance(0.0)]
    for t in np.arange(0.5, 10.01, 0.5):
        b.set_input(np.zeros(3), np.zeros(3), rates, np.zeros(4, bool))   # unchanged: no restart
        Yb.append(b.advance(t))
    assert_array_equal(Ya, np.array(Yb))
    assert a.nfev == b.nfev


def test_bad_inputs_and_a_winch_reeling_a_cable_to_zero_are_refused(fig3):
    e, y0, scale = start(fig3)
    prop = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale)
    with pytest.raises(InputError, match=r"input l0dot: expected 4 finite payout rates"):
        prop.set_input(np.zeros(3), np.zeros(3), [0.0, np.nan, 0.0, 0.0])
    with pytest.raises(InputError, match=r"input cut: expected 4 booleans"):
        prop.set_input(np.zeros(3), np.zeros(3), None, [0, 1, 0, 0])
    prop.set_input(np.zeros(3), np.zeros(3), [0.0, -1.0, 0.0, 0.0])
    y = prop.advance(30.0)                                  # l0 of cable 2 is 6 m here
    t_zero = fig3.l0[1] / 1.0
    with pytest.raises(SimulationError, match=rf"cable 2: its winch reels it in to zero unstretched length at "
                                              rf"t = {t_zero:.6g} s"):
        prop.advance(40.0)
    assert prop.t == 30.0 and np.array_equal(prop.y, y)


def test_a_cut_cable_stays_cut(fig3):
    e, y0, scale = start(fig3)
    prop = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale)
    prop.set_input(np.zeros(3), np.zeros(3), None, [True, False, False, False])
    prop.advance(1.0)
    prop.set_input(np.zeros(3), np.zeros(3), None, [False, False, False, False])
    assert prop.cut.tolist() == [True, False, False, False]


def gl_work(st, scenario, t_end, rtol, dt=0.1, nodes=8, fine=0.01):
    """The winches' work W = ∫ P_winch dt and the dissipation D = ∫ D dt over a scenario by
    Gauss-Legendre quadrature on the dense output, each interval split at the slack kinks
    (where P_winch has a corner, or with damping a jump) and where damping clips a stretched
    cable's tension to 0 (a corner), and the run at the nodes. The
    trajectory does not depend on the times asked for (test_propagator), so two runs with
    different output times are one trajectory."""
    from dataclasses import replace
    model = Model(st.case)
    rate_model = Model(replace(st.case, damping=np.ones(st.case.N)))       # for dL/dt
    # the kinks: sign changes of the gaps g = L - l0, each the root of the cubic through g and
    # dg/dt = dL/dt - l0dot at the two samples around it (Newton from the secant); found on a
    # fine grid, then again on samples 1e-4 s apart around each (with damping the tension
    # jumps at a kink, and g'' with it: the cubic is then only O(h^2) accurate)
    def kinks_on(times):
        r = st.simulate(scenario, t=times, rtol=rtol)
        cab = Cables(r.l0, rates_at(st, scenario, times), ~r.cut)
        L, Ldot, _, _, _ = rate_model._cable_quantities(r.states, cab)
        g, gd = L - r.l0, Ldot - cab.l0dot
        side = np.where(g >= 0.0, 1, -1)                     # a sample exactly at l0 counts as taut
        k, i = np.nonzero(side[1:] != side[:-1])
        h = times[k + 1] - times[k]
        g0, g1, d0, d1 = g[k, i], g[k + 1, i], gd[k, i] * h, gd[k + 1, i] * h
        x = g0 / (g0 - g1)
        for _ in range(20):                                  # Hermite cubic on x in [0, 1]
            p = (2 * x**3 - 3 * x**2 + 1) * g0 + (x**3 - 2 * x**2 + x) * d0 + (-2 * x**3 + 3 * x**2) * g1 \
                + (x**3 - x**2) * d1
            dp = (6 * x**2 - 6 * x) * g0 + (3 * x**2 - 4 * x + 1) * d0 + (-6 * x**2 + 6 * x) * g1 \
                + (3 * x**2 - 2 * x) * d1
            x = np.clip(x - p / dp, 0.0, 1.0)
        # with damping, also where a stretched cable's tension is clipped to 0 (its raw tension
        # AE (L - l0)/l0 + c (dL/dt - l0dot) changing sign while L > l0), linearly between samples
        raw = st.case.AE / r.l0 * g + st.case.damping * gd
        side = np.where((raw > 0.0) | (g <= 0.0), 1, -1)
        kc, ic = np.nonzero((side[1:] != side[:-1]) & (g[1:] > 0) & (g[:-1] > 0))
        xc = raw[kc, ic] / (raw[kc, ic] - raw[kc + 1, ic])
        return np.r_[times[k] + x * h, times[kc] + xc * (times[kc + 1] - times[kc])]

    grid = responses.time_grid(t_end, fine)
    first = kinks_on(grid)
    near = (first[:, None] + np.linspace(-2e-3, 2e-3, 41)).ravel()
    times = np.union1d(grid, near[(near > 0) & (near < t_end)])
    kinks = kinks_on(times[np.r_[True, np.diff(times) > 1e-9]])
    edges = np.union1d(responses.time_grid(t_end, dt), kinks)
    edges = edges[np.r_[True, np.diff(edges) > 1e-9]]       # symmetric cables kink together
    xg, wg = np.polynomial.legendre.leggauss(nodes)
    a, b = edges[:-1, None], edges[1:, None]
    tn = (0.5 * (b - a) * xg + 0.5 * (a + b)).ravel()
    wn = (0.5 * (b - a) * wg).ravel()
    r = st.simulate(scenario, t=np.r_[0.0, tn, t_end], rtol=rtol)
    W = float(np.sum(wn * r.winch_power[1:-1]))
    cab = Cables(r.l0, rates_at(st, scenario, r.t), ~r.cut)
    D = float(np.sum(wn * model.dissipation(r.states, cab)[1:-1]))
    return W, r, len(kinks), D


def rates_at(st, scenario, t):
    """The payout rates in force at each time t (none is a breakpoint here)."""
    s = Schedule(st.scenario(scenario), st.case.l0)
    return np.array([s.rates(x) for x in t])


def test_deploy_energy_balance_and_momentum(fig3):
    # Undamped fig3 paying out 60 ft -> 118 ft: E(t) - E(0) = ∫ P_winch dt (docs/winches.md),
    # the cables going slack and taut again many times on the way.
    st = Station(fig3)
    W, r, kinks, D = gl_work(st, "deploy", 900.0, 1e-12)
    assert D == 0.0
    dE = r.energy[-1] - r.energy[0]
    assert kinks > 20 and (r.tensions == 0).any()
    assert abs(W) > 0.3 * r.energy[0]                       # the winches do real work
    assert abs(dE - W) <= 1e-9 * abs(W)                     # measured 3.6e-12 (2e-12 of E(0))
    H = r.H
    assert np.abs(H - H[0]).max() <= 1e-10 * np.linalg.norm(H[0])
    np.testing.assert_allclose(r.l0[-1], 118 * 0.3048, rtol=1e-14)


@pytest.mark.parametrize("damping, clipped", [([2000.0, 500.0, 3000.0, 0.0], False), ([2000.0, 0.0, 0.0, 0.0], True)])
def test_damped_energy_balance_with_winches_paying_out_and_in(damping, clipped):
    # dE/dt = P_winch - D with damping on the strain rate (docs/winches.md): a damped,
    # lopsided case, cable 1 paid out then reeled in, cable 3 reeled in from t = 10 s, cables
    # going slack and taut (with damping the tension jumps at a kink), and in the second case
    # cable 1's tension clipped to 0 while it is still stretched (shortening fast).
    from dataclasses import replace
    base = general_case(tension_only=True)
    l0 = base.l0
    sc = Scenario(dq=np.r_[0.01, 0, 0, -1.0, 0.1, 0, 0, -0.01, 0], rates=np.zeros(9), t_end=120.0,
                  winch=[Winch(1, [0.0, 40.0, 80.0], [l0[0], l0[0] + 2.0, l0[0] + 1.0]),
                         Winch(3, [10.0, 70.0], [l0[2], l0[2] - 1.5])])
    case = replace(base, damping=np.array(damping), scenarios={"w": sc})
    st = Station(case)
    W, r, kinks, D = gl_work(st, "w", 120.0, 1e-12)
    dE = r.energy[-1] - r.energy[0]
    assert kinks > 0 and D > 0.5 * abs(W)                    # slack phases; damping really dissipates
    L, T = Model(case).cable_tensions(r.states, Cables(r.l0, rates_at(st, "w", r.t), ~r.cut))
    assert ((L > r.l0) & (T == 0)).any() == clipped
    assert abs(dE - (W - D)) <= 1e-9 * (abs(W) + D)          # measured 1.3e-12, 1.5e-13
    H = r.H
    assert np.abs(H - H[0]).max() <= 1e-10 * np.linalg.norm(H[0])


def test_a_cut_removes_the_strain_energy_it_held_and_keeps_the_momentum(fig3):
    st = Station(fig3)
    t = responses.time_grid(30.0, 0.1)
    r = st.simulate("cut1", t=t, rtol=1e-12)
    k = int(np.flatnonzero(t == 10.0)[0])
    assert (r.tensions[k + 1:, 0] == 0).all() and (r.tensions[:k + 1, 0] > 0).all()
    assert r.cut[k + 1:, 0].all() and not r.cut[:k + 1].any()
    # the outputs at t = 10 s are those before the cut; the energy just after it is the same
    # state without cable 1's strain energy
    model = Model(fig3)
    U1 = model.strain_energy(r.states[k:k + 1])[0] - model.strain_energy(
        r.states[k:k + 1], Cables(fig3.l0, np.zeros(4), np.array([False, True, True, True])))[0]
    after = model.energy(r.states[k:k + 1], Cables(fig3.l0, np.zeros(4), np.array([False, True, True, True])))[0]
    assert U1 > 0
    assert after == pytest.approx(r.energy[k] - U1, rel=1e-14)
    before, rest = r.energy[:k + 1], r.energy[k + 1:]
    assert np.abs(before - before[0]).max() <= 1e-10 * before[0]
    assert np.abs(rest - after).max() <= 1e-10 * after
    H = r.H
    assert np.abs(H - H[0]).max() <= 1e-10 * np.linalg.norm(H[0])


def test_the_run_lands_on_breakpoints_that_are_not_output_times(fig3):
    # A cut at 10.05 s between outputs 0.1 s apart: the result equals a run whose outputs
    # include 10.05 s (the run lands there in both), at the common times.
    sc = Scenario(dq=np.zeros(9), rates=np.zeros(9), cut=[Cut(2, 10.05)], t_end=20.0)
    st = Station(fig3)
    t = responses.time_grid(20.0, 0.1)
    a = st.simulate(sc, t=t)
    b = st.simulate(sc, t=np.union1d(t, [10.05]))
    keep = np.isin(b.t, t)
    assert_array_equal(a.states, b.states[keep])
    assert (a.tensions[a.t > 10.05, 1] == 0).all() and (a.tensions[a.t < 10.05, 1] > 0).all()


DEPLOY = {"description": "x", "separation": 130.0, "t_end": 900.0,
          "winch": [{"cable": "all", "t": [0.0, 600.0], "l0": [60.0, 118.0]}]}


def fig3_with(scenario):
    import tomllib
    from importlib import resources
    data = tomllib.loads(resources.files("cablestation.cases").joinpath("fig3.toml").read_text())
    data["scenario"] = {"s": scenario}
    return data


@pytest.mark.parametrize("change, message", [
    ({"winch": [{"cable": "all", "t": [0.0, 600.0, 600.0], "l0": [60.0, 80.0, 118.0]}]},
     r"scenario\.s\.winch\[1\]\.t: times must be strictly increasing; t\[3\] = 600.0 follows t\[2\] = 600.0"),
    ({"winch": [{"cable": 2, "t": [0.0, 600.0], "l0": [60.0, -1.0]}]},
     r"scenario\.s\.winch\[1\]\.l0: unstretched lengths must be > 0, got l0\[2\] = -1.0"),
    ({"winch": [{"cable": 2, "t": [0.0, 600.0], "l0": [0.0, 1.0]}]},
     r"scenario\.s\.winch\[1\]\.l0: unstretched lengths must be > 0, got l0\[1\] = 0.0"),
    ({"winch": [{"cable": 5, "t": [0.0], "l0": [60.0]}]},
     r"scenario\.s\.winch\[1\]\.cable: unknown cable 5 \(expected a cable number 1 to 4 or \"all\"\)"),
    ({"winch": [{"cable": "all", "t": [0.0], "l0": [60.0]}, {"cable": 3, "t": [0.0], "l0": [50.0]}]},
     r"scenario\.s\.winch\[2\]\.cable: cable 3 already has the schedule winch\[1\]"),
    ({"winch": [{"cable": 1, "t": [0.0, 1.0], "l0": [60.0]}]},
     r"scenario\.s\.winch\[1\]\.t, l0: expected lists of the same length >= 1, got 2 and 1"),
    ({"winch": [{"cable": 1, "time": [0.0], "l0": [60.0]}]}, r"scenario\.s\.winch\[1\]\.time: unknown key"),
    ({"cut": [{"cable": 1, "t": -2.0}]}, r"scenario\.s\.cut\[1\]\.t: a cut must be at t >= 0, got -2.0"),
    ({"cut": [{"cable": "all", "t": 2.0}]},
     r"scenario\.s\.cut\[1\]\.cable: unknown cable 'all' \(expected a cable number 1 to 4\)"),
    ({"cut": [{"cable": 0, "t": 2.0}]}, r"scenario\.s\.cut\[1\]\.cable: unknown cable 0"),
    ({"cut": {"cable": 1, "t": 2.0}}, r"scenario\.s\.cut: expected a list of tables"),
])
def test_bad_winch_and_cut_entries_name_the_field_and_reason(change, message):
    sc = {k: v for k, v in DEPLOY.items() if k != "winch"} | change
    with pytest.raises(CaseError, match=message):
        case_from_dict(fig3_with(sc), "f.toml")


def test_every_problem_is_reported_at_once():
    sc = {**DEPLOY, "winch": [{"cable": 9, "t": [1.0, 0.0], "l0": [-1.0, 2.0]}], "cut": [{"cable": 1, "t": -1.0}]}
    with pytest.raises(CaseError) as info:
        case_from_dict(fig3_with(sc), "f.toml")
    text = str(info.value)
    for part in ("winch[1].cable: unknown cable 9", "winch[1].t: times must be strictly increasing",
                 "winch[1].l0: unstretched lengths must be > 0", "cut[1].t: a cut must be at t >= 0"):
        assert part in text


def test_the_bundled_scenarios_convert_the_declared_units_exactly():
    case = load_case("fig3")
    FT = 0.3048
    w = case.scenario("deploy").winch[0]
    assert w.cable == "all"
    assert_array_equal(w.t, [0.0, 600.0])
    # in feet as the case declares, converted as the cables' l0 are (118 ft is the cables' l0)
    assert w.l0[1] == case.l0[0]
    np.testing.assert_allclose(w.l0, [60.0 * FT, 118.0 * FT], rtol=1e-15)
    np.testing.assert_allclose(case.scenario("deploy").separation, 130.0 * FT, rtol=1e-15)
    c = case.scenario("cut1").cut[0]
    assert (c.cable, c.t) == (1, 10.0)


def test_schedule_is_piecewise_linear_and_lands_on_its_breakpoints():
    sc = Scenario(dq=np.zeros(9), rates=np.zeros(9),
                  winch=[Winch(2, [5.0, 10.0, 30.0], [20.0, 30.0, 25.0])], cut=[Cut(1, 12.0)])
    s = Schedule(sc, np.array([35.0, 35.0, 35.0]))
    assert_array_equal(s.breakpoints, [5.0, 10.0, 12.0, 30.0])
    assert_array_equal(s.l0(0.0), [35.0, 20.0, 35.0])            # held at l0[0] before t[0]
    assert_array_equal(s.rates(0.0), [0, 0, 0])
    assert_array_equal(s.rates(5.0), [0, 2.0, 0])
    assert_array_equal(s.rates(12.0), [0, -0.25, 0])
    assert_array_equal(s.rates(30.0), [0, 0, 0])
    assert s.cut(12.0).tolist() == [True, False, False] and not s.cut(11.99).any()


def test_linear_model_refuses_a_scenario_with_winches(fig3):
    from cablestation import InputError
    with pytest.raises(InputError, match="winches and cuts are inputs of the nonlinear model only"):
        Station(fig3).simulate("deploy", model="linear")
    assert SLICES.size == 20


def cone5(damping):
    """fig3's bodies tied by a central cable and four inclined ones (a 20 ft square on the
    station, an 8 ft square on the counterweight), all damped. Cutting the central cable keeps
    the layout's mirror symmetry in z, so only in-plane motions are excited, and with inclined
    cables each of them stretches a cable to first order: the dampers damp them all (slowest
    in-plane rate 3.8e-3 1/s at c = 1e4 N s/m, from the linear model's eigenvalues). In fig3's
    parallel layout the sway and tilt modes stretch no cable to first order and damp at
    ~1e-5 1/s or not at all: a run would not settle in hours."""
    from dataclasses import replace
    fig3 = load_case("fig3")
    ft = 0.3048
    a = np.array([[35, 0, 0], [35, 10, 10], [35, -10, 10], [35, -10, -10], [35, 10, -10]]) * ft
    b = np.array([[-35, 0, 0], [-35, 4, 4], [-35, -4, 4], [-35, -4, -4], [-35, 4, -4]]) * ft
    return replace(fig3, name="cone5", a=a, b=b, AE=np.full(5, fig3.AE[0]), l0=np.full(5, fig3.l0[0]),
                   damping=np.full(5, damping), scenarios={})


def pose(y):
    """What a steady spin fixes, whatever the frame has turned by about z [m]: R in body-1
    axes, the relative attitude B Aᵀ and body 1's axes against the spin axis (A ẑ), the last
    two scaled by |R| to lengths."""
    from cablestation.rotations import quat_to_A
    A, B = quat_to_A(y[None, SLICES.quat1])[0], quat_to_A(y[None, SLICES.quat2])[0]
    R = np.linalg.norm(y[SLICES.R])
    return np.r_[A @ y[SLICES.R], (B @ A.T).ravel() * R, A[:, 2] * R]


def test_a_damped_cut_run_settles_on_the_directly_solved_equilibrium():
    from cablestation import studies
    case = cone5(1.0e4)
    st = Station(case)
    sc = Scenario(dq=np.zeros(9), rates=np.zeros(9), cut=[Cut(1, 5.0)])
    r = st.simulate(sc, t=np.linspace(0.0, 4000.0, 81), rtol=1e-10)
    H = r.H[0]
    assert np.abs(H[:2]).max() <= 1e-12 * H[2]                  # H along the spin axis
    after = studies.after_cut(case, [1], H[2])
    e = after.equilibrium
    # the solved equilibrium is a steady state of the nonlinear model at the new spin rate
    y_e = coords.state_from_q(e, after.Omega, np.zeros(9), np.zeros(9))
    rhs = Model(after.case).rhs(0.0, y_e)
    assert np.abs(rhs).max() <= 1e-9 * np.abs(y_e).max() * after.Omega
    assert after.Omega < case.Omega                            # further apart: spins slower
    dev = np.abs(pose(r.states[-1]) - pose(y_e))
    assert dev.max() <= 1e-6
    assert abs(r.separation[-1] - e.separation) <= 1e-6
    assert np.abs(pose(r.states[5]) - pose(y_e)).max() > 1e-3   # it did move: 0.14 m at the cut
    assert (r.tensions[r.t > 5.0, 0] == 0).all()


def test_the_csv_carries_the_winch_columns_only_when_winches_or_cuts_acted(fig3):
    st = Station(fig3)
    cols = st.simulate("cut1", t_end=20.0, dt=1.0).columns()
    assert cols["cut_1"].tolist() == [0.0] * 11 + [1.0] * 10       # the output at 10 s is before the cut
    assert_array_equal(cols["l0_2"], np.full(21, fig3.l0[1]))
    assert "winch_power" in cols and "l0_1" not in st.simulate("case1", t_end=2.0, dt=1.0).columns()


def test_a_scenario_given_to_the_station_is_checked_against_the_case(fig3):
    sc = Scenario(dq=np.zeros(9), rates=np.zeros(9), cut=[Cut(9, 1.0)],
                  winch=[Winch(2, [0.0, 1.0], [30.0, -1.0])])
    with pytest.raises(CaseError) as info:
        Station(fig3).simulate(sc, t_end=2.0)
    assert "scenario.cut[1].cable: unknown cable 9 (expected a cable number 1 to 4)" in str(info.value)
    assert "scenario.winch[1].l0: unstretched lengths must be > 0, got l0[2] = -1.0" in str(info.value)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=cases(), seed=st.integers(0, 2**32 - 1))
def test_energy_balance_and_momentum_on_generated_designs(case, seed):
    # Generated designs (two-sided cables, about half of them damped), each cable on a winch
    # of its own paying out or reeling in at a rate that changes at 10 s, one cable cut at
    # 20 s: E(end) - E(0) = ∫ (P_winch - D) dt - U_cut(20 s), and H is kept.
    from dataclasses import replace
    rng = np.random.default_rng(seed)
    n, l0 = case.N, case.l0
    ends = l0[:, None] * (1 + rng.uniform(-0.01, 0.01, size=(n, 2)))
    k_cut = int(rng.integers(n))
    sc = Scenario(dq=rng.normal(size=9) * np.r_[[0.005] * 3, [0.05] * 3, [0.005] * 3], rates=np.zeros(9),
                  winch=[Winch(k + 1, [0.0, 10.0, 30.0], [l0[k], ends[k, 0], ends[k, 1]]) for k in range(n)],
                  cut=[Cut(k_cut + 1, 20.0)], t_end=30.0)
    case = replace(case, damping=np.where(rng.random(n) < 0.5, 2000.0, 0.0), scenarios={"w": sc})
    station = Station(case)
    W, r, _, D = gl_work(station, "w", 30.0, 1e-12)       # two-sided: no kinks, splits harmless
    # the strain energy cable k_cut held at the cut, from the state there (the output at 20 s
    # is the one before the cut; the trajectory does not depend on the times asked for)
    at = station.simulate("w", t=[0.0, 20.0], rtol=1e-12)
    cab = Cables(at.l0[-1], np.zeros(n), np.ones(n, bool))
    model = Model(case)
    U_cut = (model.strain_energy(at.states[-1:], cab) - model.strain_energy(
        at.states[-1:], cab._replace(alive=np.arange(n) != k_cut)))[0]
    dE = r.energy[-1] - r.energy[0]
    assert abs(dE - (W - D - U_cut)) <= 1e-9 * (abs(W) + D + U_cut)
    H = r.H
    assert np.abs(H - H[0]).max() <= 1e-10 * np.linalg.norm(H[0])
