"""The station on a circular orbit (issue 20, docs/orbit.md): the gravity gradient against the
gradient of its potential, the two kernel paths, the Jacobi integral, the averaged precession
of the spin axis, the case file's [orbit], the faces, and the orbit-free results kept bit for
bit."""

import io
import json
import os
import subprocess
import sys
import tarfile
import textwrap
from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from design_corpus import corpus
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

import cablestation as cs
from cablestation import CaseError, InputError, compiled, coords, propagator, responses
from cablestation import equilibrium as eqm
from cablestation.case import Orbit
from cablestation.caseio import case_from_dict
from cablestation.core import invariants, kernel
from cablestation.core import orbit as gg
from cablestation.nonlinear import SLICES, Model

from conftest import cases, general_case

LEO = 0.00113
"""Orbit rate at 400 km [rad/s] (issue 20: n = 0.00113 rad/s for fig3 at 400 km)."""
DAY, SIX_HOURS = 86400.0, 21600.0
BASE = "6453c18"
"""The commit this work started from: main's code without the orbit, for the bit-for-bit check."""
REPO = Path(__file__).resolve().parents[1]
FIG3_TEXT = resources.files("cablestation.cases").joinpath("fig3.toml").read_text()


def on_orbit(case, tilt_deg=30.0, anomaly=0.3, rate=LEO):
    return replace(case, orbit=Orbit(rate, np.radians(tilt_deg), anomaly))


def run(case, q0, qdot0, t, rtol=1e-10, compiled_path=None):
    """States, Jacobi integral, energy and inertial H of a free run on case.orbit, on one path."""
    e = eqm.solve(case)
    model = Model(case)
    y0 = coords.state_from_q(e, case.Omega, q0, qdot0)
    prop = propagator.Propagator(model, t[0], y0, rtol, propagator.tolerance_scale(case, e, y0),
                                 compiled=compiled_path)
    Y = prop.run(t)
    E, H = model.energy(Y), model.angular_momentum(t, Y)
    return Y, model.jacobi(t, Y, E=E, H=H), E, H, prop


def drift(x):
    """max |x - x[0]| / |x[0]|."""
    return float(np.abs(x - x[0]).max() / abs(x[0]))


def system_inertia(case, e):
    """The whole system's inertia about its centre of mass at equilibrium, spin axes [kg m²]:
    Aᵀ I1 A + Bᵀ I2 B + m (R² 1 - R Rᵀ)."""
    R = np.asarray(e.R)
    return (e.A.T @ case.body1.inertia @ e.A + e.B.T @ case.body2.inertia @ e.B
            + case.m * (R @ R * np.eye(3) - np.outer(R, R)))


def node_azimuth(H, tilt):
    """The azimuth of H about the orbit normal ĥ, from the line of nodes x̂, unwrapped [rad]."""
    h = np.array(gg.normal(tilt))
    e1 = np.array([1.0, 0.0, 0.0])
    e2 = np.cross(h, e1)
    return np.unwrap(np.arctan2(H @ e2, H @ e1))


def compiled_kernel():
    pytest.importorskip("numba", reason="the compiled path needs numba (pip install 'cablestation[fast]')")
    return compiled.kernel()


def quat_times(q, p):
    """The quaternion product q ⊗ p (scalar first)."""
    q0, qv, p0, pv = q[0], np.asarray(q[1:]), p[0], np.asarray(p[1:])
    return np.r_[q0 * p0 - qv @ pv, q0 * pv + p0 * qv + np.cross(qv, pv)]


def affordable_designs():
    """Generated designs (tests/design_corpus.py, seed 20) with a steady spin, spinning more than
    3 times per orbit at LEO, with an axial frequency sqrt(Σk/m) under 5 rad/s, cheapest first.
    The station regime: a spin slower than the orbit lets the gradient fold the cables, and
    the point-like bodies then fall through each other (the model has no contact); a day of
    the stiffer designs takes the compiled path minutes."""
    out = []
    for c in corpus(40, seed=20):
        w = np.sqrt(np.sum(c.k) / c.m)
        if w >= 5.0 or abs(c.Omega) < 3 * LEO:
            continue
        try:
            e = eqm.solve(c)
        except cs.CablestationError:
            continue
        out.append((w, c, e))
    return [(c, e) for _, c, e in sorted(out, key=lambda x: x[0])]


def design_start(e):
    """A small perturbation of a design's equilibrium: (q0, qdot0)."""
    sep = float(np.linalg.norm(e.R))
    return np.r_[0.01, -0.01, 0.005, 0.01 * sep, 0.0, 0.0, 0.0, 0.01, -0.01], np.full(9, 1e-4)


# ------------------------------------------------------------------ the model
def check_gradient(case, t, y):
    """The RHS on an orbit minus the orbit-free RHS is the gravity gradient alone: m R'' gains F
    and I_i w_i' gains tau_i. Each must be -dV/dx of Model.orbit_potential, by central
    differences: in R (spin axes), and in a small rotation of body i about its axis k (body
    axes), the attitude quaternion turned to q ⊗ (cos(a/2), sin(a/2) e_k)."""
    free, model = Model(replace(case, orbit=None)), Model(case)
    d = model.rhs(t, y) - free.rhs(t, y)
    F = case.m * d[SLICES.Rdot]
    torques = [case.body1.inertia @ d[SLICES.omega1], case.body2.inertia @ d[SLICES.omega2]]
    h = 1e-3 * np.linalg.norm(y[SLICES.R])
    grad_R = np.zeros(3)
    for k in range(3):
        yp, ym = y.copy(), y.copy()
        yp[7 + k] += h
        ym[7 + k] -= h
        grad_R[k] = (model.orbit_potential(t, yp) - model.orbit_potential(t, ym)) / (2 * h)
    # V is quadratic in R: central differences are exact but for rounding (~1e-16 V / h)
    assert_allclose(F, -grad_R, rtol=1e-6, atol=1e-9 * np.abs(F).max())
    assert np.abs(F).max() > 0.0
    a = 1e-5
    for quat, tau in zip((SLICES.quat1, SLICES.quat2), torques, strict=True):
        grad = np.zeros(3)
        for k in range(3):
            yp, ym = y.copy(), y.copy()
            turn = np.r_[np.cos(a / 2), np.sin(a / 2) * np.eye(3)[k]]
            yp[quat] = quat_times(y[quat], turn)
            ym[quat] = quat_times(y[quat], turn * [1, -1, -1, -1])
            grad[k] = (model.orbit_potential(t, yp) - model.orbit_potential(t, ym)) / (2 * a)
        # truncation ~ a² V''' ~ 1e-10 relative; rounding ~ 1e-16 V / a: within 1e-6 of |tau|
        assert_allclose(tau, -grad, rtol=1e-6, atol=1e-6 * np.abs(tau).max())
        assert np.abs(tau).max() > 0.0


@pytest.mark.parametrize("which", ["fig3", "general"])
def test_force_and_torques_are_minus_the_gradient_of_the_potential(fig3, which):
    case = on_orbit(fig3 if which == "fig3" else general_case(), tilt_deg=37.0)
    e = eqm.solve(case)
    rng = np.random.default_rng(20)
    for _ in range(4):
        y = coords.state_from_q(e, case.Omega, rng.normal(size=9) * 0.3, rng.normal(size=9) * 0.01)
        y[SLICES.R] += rng.normal(size=3) * 5.0
        check_gradient(case, rng.uniform(0.0, DAY), y)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases(), st.floats(0.0, np.pi), st.floats(-np.pi, np.pi), st.floats(0.0, DAY), st.integers(0, 2**32 - 1))
def test_force_and_torques_are_minus_the_gradient_of_the_potential_on_random_cases(case, tilt, anomaly, t, seed):
    case = replace(case, orbit=Orbit(LEO, tilt, anomaly))
    rng = np.random.default_rng(seed)
    e = eqm.solve(case)
    y = coords.state_from_q(e, case.Omega, rng.normal(size=9) * 0.3, rng.normal(size=9) * 0.01)
    check_gradient(case, t, y)


def test_the_systems_torque_is_the_rigid_body_gravity_gradient_torque(fig3):
    # Summed over the system (Σ Aᵀ τ_i + R × F about the centre of mass), the terms are the
    # rigid-body torque 3 n² ô × (I ô) of the whole system's inertia I = Σ Aᵀ I_i A + m (R² 1 - R Rᵀ);
    # for fig3 at LEO it is of order 3 n² (C - A) ~ 1e2 N m (issue 20).
    case = on_orbit(fig3, tilt_deg=30.0, anomaly=0.7)
    e = eqm.solve(case)
    I = system_inertia(case, e)
    y = coords.state_from_q(e, case.Omega, np.zeros(9), np.zeros(9))
    model, free = Model(case), Model(replace(case, orbit=None))
    t = 1234.5
    d = model.rhs(t, y) - free.rhs(t, y)
    F = case.m * d[SLICES.Rdot]
    tau = (e.A.T @ (case.body1.inertia @ d[SLICES.omega1]) + e.B.T @ (case.body2.inertia @ d[SLICES.omega2])
           + np.cross(y[SLICES.R], F))
    o = np.array(gg.vertical_spin(t, LEO, np.radians(30.0), 0.7, case.Omega))
    rigid = 3 * LEO**2 * np.cross(o, I @ o)
    assert_allclose(tau, rigid, rtol=1e-9, atol=1e-9 * np.abs(rigid).max())
    scale = 3 * LEO**2 * (I[2, 2] - I[0, 0])
    assert 100.0 < scale < 1000.0
    assert 0.05 * scale < np.linalg.norm(tau) <= scale


@pytest.mark.parametrize("which", ["fig3", "general-slack", "ring40"])
def test_the_compiled_rhs_and_invariants_equal_the_model_on_an_orbit(fig3, which):
    k = compiled_kernel()
    if which == "ring40":
        ang = np.linspace(0, 2 * np.pi, 40, endpoint=False)
        ring = 3.0 * np.column_stack([np.zeros(40), np.cos(ang), np.sin(ang)])
        base = replace(fig3, a=ring + [fig3.a[0, 0], 0, 0], b=ring + [fig3.b[0, 0], 0, 0],
                       AE=np.full(40, fig3.AE[0] / 10), l0=np.full(40, fig3.l0[0]), damping=np.full(40, 50.0),
                       scenarios={})
    else:
        base = fig3 if which == "fig3" else general_case(tension_only=True)
    case = on_orbit(base, tilt_deg=41.0, anomaly=-1.2)
    model = Model(case)
    e = eqm.solve(case)
    P = kernel.params(model.Omega, model.m, model.tension_only, model.damped, model.I1, model.I2, model.T_ext,
                      model.a, model.b, model.AE, model.l0, model.c, model.l0dot, model.alive, model.t_ref,
                      (model.n, model.tilt, model.anomaly))
    assert P[kernel.P_ORBIT_RATE] == LEO and P[kernel.P_ORBIT_TILT] == np.radians(41.0)
    assert P[kernel.P_ORBIT_ANOMALY] == -1.2
    rng = np.random.default_rng(3)
    out, out_np = np.zeros(invariants.inv_size(case.N)), [0.0] * invariants.inv_size(case.N)
    for _ in range(20):
        y = coords.state_from_q(e, case.Omega, rng.normal(size=9) * 0.05, rng.normal(size=9) * 0.01)
        t = rng.uniform(0.0, DAY)
        ref, got = model.rhs(t, y), k.rhs(t, y, P)
        if case.N <= 12:                          # the scalar RHS: the same operations in the same order
            np.testing.assert_array_equal(got, ref)
        assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
        # J of one state from the core's invariants (energy, H), on both paths
        J = model.jacobi(t, y)
        core = compiled.core()
        assert core.invariants.invariants(t, y, P, out) == invariants.INV_OK
        E, H = out[invariants.INV_ENERGY], out[invariants.INV_H:invariants.INV_H + 3]
        assert k.state_jacobi(t, y, P, E, *H) == pytest.approx(J, rel=1e-13)
        assert invariants.invariants(t, y, P, out_np) == invariants.INV_OK
        E, H = out_np[invariants.INV_ENERGY], out_np[invariants.INV_H:invariants.INV_H + 3]
        assert kernel.state_jacobi(t, y, P, E, *H) == pytest.approx(J, rel=1e-13)
        assert kernel.state_jacobi(t, y, P, E, *H) != E          # the orbit's share is there


def test_the_compiled_path_compiles_orbit_from_its_own_copy():
    # compiled.py copies the whole core, orbit.py with it, and binds the kernel's orbit calls
    # (an absolute import of a sibling) to numba's compiled copies (a Python function there
    # would not compile).
    k = compiled_kernel()
    import numba

    folder = compiled.core_path()[0]
    assert (folder / "orbit.py").read_bytes() == compiled.CORE_SOURCES["orbit.py"]
    for name in ("vertical_spin", "relative_force", "body_torque", "relative_potential", "body_potential", "jacobi"):
        f = getattr(k, name)
        assert isinstance(f, numba.core.registry.CPUDispatcher), name
        assert Path(f.py_func.__code__.co_filename) == folder / "orbit.py"


def test_the_compiled_cores_tags_hash_orbit_py(monkeypatch):
    # the ahead-of-time module (kernel.sample, compiled with the orbit terms in) is rebuilt
    # when orbit.py changes, as numba's copy of the core is
    pytest.importorskip("numba")
    before = (compiled.core_path()[0], compiled.aot_path())
    sources = {**compiled.CORE_SOURCES, "orbit.py": compiled.CORE_SOURCES["orbit.py"] + b"\n# changed\n"}
    monkeypatch.setattr(compiled, "CORE_SOURCES", sources)
    after = (compiled.core_path()[0], compiled.aot_path())
    assert before[0] != after[0] and before[1] != after[1]


# ------------------------------------------------------------------ the Jacobi integral
@pytest.mark.parametrize("compiled_path", [False, True], ids=["numpy", "compiled"])
def test_jacobi_is_conserved_on_both_paths(fig3, compiled_path):
    # Short variant of the day below: Case I's rates, 600 s at LEO, tilt 30°. J holds to 1e-12
    # (4.5e-13 measured) while the energy alone changes by 3e-4: the orbit's work.
    if compiled_path:
        compiled_kernel()
    case = on_orbit(fig3)
    q0, qdot0 = cs.Station(case).initial_conditions("case1")
    t = responses.time_grid(600.0, 10.0)
    Y, J, E, H, prop = run(case, q0, qdot0, t, compiled_path=compiled_path)
    assert prop.compiled == compiled_path
    assert drift(J) < 1e-12
    assert drift(E) > 1e-5


def test_both_paths_take_the_same_steps_on_an_orbit(fig3):
    compiled_kernel()
    case = on_orbit(fig3, tilt_deg=60.0)
    q0, qdot0 = cs.Station(case).initial_conditions("case2")        # slack kinks too
    t = responses.time_grid(60.0, 0.5)
    a, b = (run(case, q0, qdot0, t, compiled_path=c) for c in (False, True))
    assert a[4].nfev == b[4].nfev and a[4].events == b[4].events > 0
    np.testing.assert_array_equal(a[0], b[0])


def test_jacobi_is_conserved_on_generated_designs():
    # Short variant: 3000 s of three generated designs (rtol 1e-12: off orbit the integrator
    # keeps their energy to ~1e-10 over 3000 s at rtol 1e-12, and to ~5e-9 at 1e-10).
    compiled_kernel()
    designs = affordable_designs()[:3]
    assert len(designs) == 3
    for c, e in designs:
        q0, qdot0 = design_start(e)
        t = np.linspace(0.0, 3000.0, 61)
        _, J, E, _, _ = run(on_orbit(c, tilt_deg=28.6, anomaly=1.0), q0, qdot0, t, rtol=1e-12)
        assert drift(J) < 1e-9, c.name


@pytest.mark.slow
@pytest.mark.parametrize("compiled_path", [False, True], ids=["numpy", "compiled"])
def test_jacobi_is_conserved_over_a_day_on_fig3(fig3, compiled_path):
    # Issue 20: 1e-9 relative over a day at LEO (7.3e-11 measured; the compiled path takes 12 s,
    # the numpy path minutes).
    if compiled_path:
        compiled_kernel()
    case = on_orbit(fig3)
    q0, qdot0 = cs.Station(case).initial_conditions("case1")
    _, J, E, _, _ = run(case, q0, qdot0, np.linspace(0.0, DAY, 289), compiled_path=compiled_path)
    assert drift(J) < 1e-9
    assert drift(E) > 1e-5


@pytest.mark.slow
def test_jacobi_is_conserved_over_a_day_on_generated_designs():
    # rtol 1e-13 for two-sided cables: at 1e-12 the integrator itself lets design32's energy
    # drift by 2.6e-9 over a day off orbit (J on the orbit: 2.5e-9), at 1e-13 J keeps to 2e-10.
    # rtol 1e-12 for tension-only ones: at 1e-13 their kinks are asked for to within less than
    # the spacing of floating-point times late in a day, and the integrator crawls. ~15 min.
    compiled_kernel()
    designs = affordable_designs()
    assert len(designs) == 10
    for c, e in designs:
        q0, qdot0 = design_start(e)
        _, J, _, _, _ = run(on_orbit(c, tilt_deg=28.6, anomaly=1.0), q0, qdot0, np.linspace(0.0, DAY, 97),
                            rtol=1e-12 if c.tension_only else 1e-13)
        assert drift(J) < 1e-9, c.name


# ------------------------------------------------------------------ the spin axis
def test_the_spin_axis_precesses_at_the_averaged_rigid_body_rate(fig3):
    # Issue 20: H precesses about ĥ at ω_p = -(3/2)(n²/Ω)((C - (A + B)/2)/C) cos β, with A, B, C
    # the system's inertia about x, y, z at equilibrium (the averaged rigid-body rate); fig3,
    # tilt 30°, 6 h from the equilibrium: within 3 % (0.24 % measured; the independent
    # statement: 0.195 %).
    case = on_orbit(fig3, tilt_deg=30.0, anomaly=0.0)
    st = cs.Station(case)
    r = st.simulate(q0=np.zeros(9), qdot0=np.zeros(9), t_end=SIX_HOURS, dt=30.0)
    I = system_inertia(case, st.equilibrium)
    A, B, C = np.diag(I)
    beta = np.radians(30.0)
    w_p = -1.5 * LEO**2 / case.Omega * (C - (A + B) / 2) / C * np.cos(beta)
    psi = node_azimuth(r.H, beta)
    rate = np.polyfit(r.t, psi, 1)[0]
    assert rate == pytest.approx(w_p, rel=0.03)
    assert abs(psi[-1] - psi[0]) > 0.15                 # the issue's ~0.2 rad in 6 h
    # it precesses about ĥ: the angle between H and ĥ stays β
    h = np.array(gg.normal(beta))
    assert_allclose(r.spin_axis @ h, np.cos(beta), atol=2e-3)
    assert_allclose(r.spin_axis, r.H / np.linalg.norm(r.H, axis=1)[:, None], rtol=1e-15)


@pytest.mark.parametrize("which", ["fig3", "general"])
def test_tilt_zero_the_spin_axis_stays_put_apart_from_the_2n_ripple(fig3, which):
    # ĥ ∥ ẑ: ô stays in the spin plane, and ẑ is a principal axis of the spinning system, so the
    # torque 3 n² ô × (I ô) is along ẑ: it ripples the spin rate (at twice the rate of ô relative
    # to the bodies) and leaves the axis where it is. Measured from the equilibrium over 6 h, the
    # axis moves by 2e-16 rad (fig3) and 5e-11 rad (the general case's products of inertia, through
    # the cables' small deformation); a tilt of 30° moves it by > 0.15 rad (above).
    case = on_orbit(fig3 if which == "fig3" else general_case(), tilt_deg=0.0, anomaly=0.4)
    st = cs.Station(case)
    r = st.simulate(q0=np.zeros(9), qdot0=np.zeros(9), t_end=SIX_HOURS, dt=30.0)
    off = np.hypot(r.spin_axis[:, 0], r.spin_axis[:, 1])          # sine of the angle from ẑ
    assert off.max() < (1e-14 if which == "fig3" else 1e-9)
    # no secular drift: the last orbit's largest excursion is no larger than the first's
    per = int(round(2 * np.pi / LEO / 30.0))
    assert off[-per:].max() < 1.5 * off[:per].max() + 1e-15
    # the spin rate ripples: the torque along ẑ does work
    assert np.ptp(r.H[:, 2]) > 1e-9 * abs(r.H[0, 2])


# ------------------------------------------------------------------ case files
def test_the_orbit_table_in_the_cases_units(fig3):
    # fig3 declares degrees and seconds: rate in deg/s, tilt and anomaly in deg
    text = FIG3_TEXT + "\n[orbit]\nrate = 0.06474\ntilt = 30.0\nanomaly = 90.0\n"
    text += "\n[scenario.leo]\nt_end = 21600.0\n[scenario.leo.orbit]\nrate = 0.06474\ntilt = 60.0\n"
    import tomllib

    case = case_from_dict(tomllib.loads(text), "leo.toml")
    assert case.orbit == Orbit(np.radians(0.06474), np.radians(30.0), np.radians(90.0))
    assert case.scenario("leo").orbit == Orbit(np.radians(0.06474), np.radians(60.0), 0.0)
    assert case.scenario("case1").orbit is None
    st = cs.Station(case)
    assert st.orbit("leo").tilt == pytest.approx(np.radians(60.0), rel=1e-15)
    assert st.orbit("case1") is case.orbit and st.orbit() is case.orbit
    assert fig3.orbit is None


@pytest.mark.parametrize("table, errmsg", [
    ("rate = -0.01", r"orbit\.rate: must be an angular rate >= 0 \(0: no orbit\), got -0\.01"),
    ("rate = 0.06\ntilt = 'high'", r"orbit\.tilt: expected a number, got 'high'"),
    ("rate = nan", r"orbit\.rate: must be finite, got nan"),
    ("rate = 0.06\ntilts = 3.0", r"orbit\.tilts: unknown key \(did you mean 'tilt'\? allowed: anomaly, rate, tilt\)"),
    ("tilt = 3.0", r"orbit\.rate: missing"),
    ("rate = true", r"orbit\.rate: expected a number, got True"),
])
def test_bad_orbit_tables_name_the_field(table, errmsg):
    import tomllib

    with pytest.raises(CaseError, match=errmsg):
        case_from_dict(tomllib.loads(FIG3_TEXT + "\n[orbit]\n" + table + "\n"), "bad.toml")
    # the same table in a scenario names the scenario
    text = FIG3_TEXT + "\n[scenario.leo.orbit]\n" + table + "\n"
    with pytest.raises(CaseError, match="scenario.leo." + errmsg):
        case_from_dict(tomllib.loads(text), "bad.toml")


def test_orbit_not_a_table_and_bad_orbit_objects():
    import tomllib

    with pytest.raises(CaseError, match=r"orbit: expected a table \[orbit\]"):
        case_from_dict(tomllib.loads("orbit = 3\n" + FIG3_TEXT), "bad.toml")
    with pytest.raises(CaseError, match=r"orbit\.tilt: all entries must be finite"):
        Orbit(LEO, np.inf)
    with pytest.raises(CaseError, match=r"orbit\.rate: must be an angular rate >= 0"):
        Orbit(-LEO)
    with pytest.raises(CaseError, match="orbit: expected an Orbit or None"):
        replace(cs.load_case("fig3"), orbit=(LEO, 0.0, 0.0))


# ------------------------------------------------------------------ faces
def test_the_linear_model_and_compare_refuse_an_orbit(fig3):
    st = cs.Station(on_orbit(fig3))
    with pytest.raises(InputError, match=r"orbit: the linear model is the orbit-free system's .* use the nonlinear"):
        st.simulate("case1", model="linear", t_end=1.0)
    with pytest.raises(InputError, match=r"orbit: compare \(it runs the linear model\) is the orbit-free"):
        st.compare("case1", t_end=1.0)
    # rate 0 is no orbit: both run
    st0 = cs.Station(on_orbit(fig3, rate=0.0))
    assert st0.simulate("case1", model="linear", t_end=1.0).t[-1] == 1.0


def test_simulate_on_an_orbit_adds_jacobi_and_spin_axis_to_the_csv(fig3):
    case = on_orbit(fig3)
    r = cs.Station(case).simulate("case1", t_end=2.0, dt=1.0)
    cols = r.columns()
    assert list(cols)[-4:] == ["jacobi", "spin_axis_1", "spin_axis_2", "spin_axis_3"]
    assert r.units()["jacobi"] == "J"
    assert_allclose(cols["jacobi"], Model(case).jacobi(r.t, r.states), rtol=1e-15)
    assert r.orbit == case.orbit
    off = cs.Station(fig3).simulate("case1", t_end=2.0, dt=1.0)
    assert "jacobi" not in off.columns()
    np.testing.assert_array_equal(off.jacobi, off.energy)       # off orbit J = E


def test_cli_simulate_honours_orbit_and_compare_refuses(capsys, tmp_path):
    from cablestation.cli import main

    path = tmp_path / "leo.toml"
    path.write_text(FIG3_TEXT + "\n[scenario.leo]\nt_end = 20.0\n[scenario.leo.orbit]\nrate = 0.06474\ntilt = 30.0\n")
    assert main(["simulate", str(path), "--scenario", "leo", "--dt", "10"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split(",")[-4:] == ["jacobi", "spin_axis_1", "spin_axis_2", "spin_axis_3"]
    assert len(out) == 4
    assert main(["simulate", str(path), "--scenario", "case1", "--t-end", "1"]) == 0      # off orbit
    assert "jacobi" not in capsys.readouterr().out.splitlines()[0]
    assert main(["compare", str(path), "--scenario", "leo"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("cablestation: error: orbit: compare") and err.count("\n") == 1


# ------------------------------------------------------------------ off orbit: today's results
BASE_SCRIPT = textwrap.dedent("""
    import json, sys
    import numpy as np
    import cablestation
    assert cablestation.__file__.startswith(sys.argv[1]), cablestation.__file__
    st = cablestation.Station("fig3")
    out = {}
    for name, kw in (("case1", dict(t_end=60.0)), ("cut1", dict(t_end=20.0)), ("deploy", dict(t_end=30.0, dt=0.5))):
        r = st.simulate(name, **kw)
        out[name] = {"csv": r.to_csv(), "states": r.states.tolist(), "energy": r.energy.tolist(),
                     "H": r.H.tolist(), "nfev": r.nfev}
    json.dump(out, sys.stdout)
""")


def base_runs(tmp_path_factory, numba):
    """fig3's case1, cut1 and deploy as main's code before the orbit computes them, in a fresh
    process on BASE's package (git archive), on the numpy path or the compiled one."""
    try:
        tar = subprocess.run(["git", "-C", str(REPO), "archive", BASE, "cablestation"], capture_output=True,
                             check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip(f"needs the git history of the repository (commit {BASE})")
    root = tmp_path_factory.mktemp("base")
    with tarfile.open(fileobj=io.BytesIO(tar)) as t:
        # the "data" filter where this Python has it (3.11.4 on; 3.11.2 is Debian 12's)
        t.extractall(root, **({"filter": "data"} if hasattr(tarfile, "data_filter") else {}))
    env = {**os.environ, "PYTHONPATH": str(root), "CABLESTATION_NUMBA": "1" if numba else "0"}
    done = subprocess.run([sys.executable, "-c", BASE_SCRIPT, str(root)], capture_output=True, text=True, env=env,
                          cwd=root)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def assert_same_as_base(base, compiled_path, monkeypatch):
    monkeypatch.setenv("CABLESTATION_NUMBA", "1" if compiled_path else "0")
    st = cs.Station("fig3")
    for name, kw in (("case1", dict(t_end=60.0)), ("cut1", dict(t_end=20.0)), ("deploy", dict(t_end=30.0, dt=0.5))):
        r = st.simulate(name, **kw)
        ref = base[name]
        assert r.to_csv() == ref["csv"], name
        np.testing.assert_array_equal(r.states, ref["states"])
        np.testing.assert_array_equal(r.energy, ref["energy"])
        np.testing.assert_array_equal(r.H, ref["H"])
        assert r.nfev == ref["nfev"]
        # rate 0 is the same: the orbit's branches are skipped, whatever its tilt and anomaly
        r0 = cs.Station(on_orbit(st.case, tilt_deg=50.0, anomaly=1.0, rate=0.0)).simulate(name, **kw)
        np.testing.assert_array_equal(r0.states, r.states)


def test_without_an_orbit_results_are_todays_bit_for_bit_numpy_path(tmp_path_factory, monkeypatch):
    assert_same_as_base(base_runs(tmp_path_factory, numba=False), False, monkeypatch)


@pytest.mark.slow
def test_without_an_orbit_results_are_todays_bit_for_bit_compiled_path(tmp_path_factory, monkeypatch):
    # compiles main's kernel too (~1 min once per cache folder)
    compiled_kernel()
    assert_same_as_base(base_runs(tmp_path_factory, numba=True), True, monkeypatch)


def test_a_kink_prediction_through_coincident_times_predicts_nothing_on_both_paths():
    # Late in a long run (a day at LEO, rtol 1e-13, tension-only cables going slack) the three
    # times of the quadratic kink prediction can coincide in floating point: the compiled path
    # raised ZeroDivisionError there, the numpy path divided to NaN and predicted nothing.
    xs = np.array([72000.0, 72000.0, 72000.0 + 1e-9])
    gs = np.array([[0.01, -0.02], [0.005, -0.01], [0.001, -0.001]])
    lo, hi, g_lo = 72000.0 + 1e-9, 72001.0, gs[2].copy()
    assert kernel.first_root(xs, gs, lo, hi, g_lo) == hi
    assert compiled_kernel().first_root(xs, gs, lo, hi, g_lo) == hi
