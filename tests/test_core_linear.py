"""The compiled core's linear model (core/linear.py) and invariant outputs (core/invariants.py):
equal to the library (linear.linearize, responses.linear_propagator and linear_outputs,
nonlinear.Model's invariants) as plain Python and compiled by numba, on fig3, the bundled
cases, generated designs and hypothesis cases; and each checked once more independently (K,
C and B_l against central differences of the kernel's RHS, Φ and Γ by the semigroup law,
the energy balance along a damped run with a winch)."""

import dataclasses
import functools
from pathlib import Path

import numpy as np
import pytest
from design_corpus import corpus
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cablestation import coords, linear, propagator, responses
from cablestation import equilibrium as eqm
from cablestation.caseio import load_case
from cablestation.core import invariants as core_invariants
from cablestation.core import kernel
from cablestation.core import linear as core_linear
from cablestation.nonlinear import Cables, Model

from conftest import cases, general_case

EPS = np.finfo(float).eps
BUNDLED = sorted(p.stem for p in (Path(linear.__file__).parent / "cases").glob("*.toml"))


# ---------------------------------------------------------------- the two ways to run the core
def compile_core():
    """The compiled core's linear and invariants modules (cablestation.compiled.core: every core
    function compiled by numba, calls between modules bound to the compiled copies)."""
    pytest.importorskip("numba", reason="the compiled core needs numba")
    from cablestation import compiled

    core = compiled.core()
    return core.linear, core.invariants


@pytest.fixture(scope="module")
def jitted():
    return compile_core()


@pytest.fixture(params=["plain", "compiled"])
def lin(request):
    return core_linear if request.param == "plain" else request.getfixturevalue("jitted")[0]


@pytest.fixture(params=["plain", "compiled"])
def inv(request):
    return core_invariants if request.param == "plain" else request.getfixturevalue("jitted")[1]


def params_of(model):
    """The kernel's P of a model with its current torques and cable inputs (as the propagator builds it)."""
    m = model
    return kernel.params(m.Omega, m.m, m.tension_only, m.damped, m.I1, m.I2, m.T_ext, m.a, m.b, m.AE, m.l0, m.c,
                         m.l0dot, m.alive, m.t_ref)


def rel(x, ref):
    """Frobenius-norm relative difference."""
    return float(np.linalg.norm(x - ref) / np.linalg.norm(ref))


# ---------------------------------------------------------------- the designs
def slack_case():
    """general_case with tension-only cables, one of them too long to be taut at equilibrium."""
    base = general_case(tension_only=True)
    return dataclasses.replace(base, name="general-slack", l0=base.l0 * [1.0, 1.0, 1.1, 1.0],
                               damping=np.array([200.0, 0.0, 50.0, 400.0]))


def damped(case, c=300.0):
    return dataclasses.replace(case, name=f"{case.name}-damped", damping=c * np.linspace(0.5, 1.5, case.N))


NAMED = {"fig3": lambda: load_case("fig3"), "general": general_case, "general-damped": lambda: damped(general_case()),
         "general-slack": slack_case, **{f"bundled-{n}": (lambda n=n: load_case(n)) for n in BUNDLED}}
DESIGNS = corpus(24, seed=11)


def solved(case):
    e = eqm.solve(case)
    return e, linear.linearize(case, e)


# ---------------------------------------------------------------- 1. M, C, K, B_u, B_l
def core_model(lin, case, e):
    n = case.N
    M, C, K, Bu, Bl = np.empty((9, 9)), np.empty((9, 9)), np.empty((9, 9)), np.empty((9, 6)), np.empty((9, n))
    status = lin.linear_model(params_of(Model(case)), np.array(e.p), e.active.astype(float), M, C, K, Bu, Bl)
    assert status == lin.LIN_OK
    return M, C, K, Bu, Bl


def check_equal_to_linearize(lin, case, rtol=1e-12):
    e, lm = solved(case)
    got = core_model(lin, case, e)
    worst = 0.0
    for name, x, ref in zip("M C K B_u B_l".split(), got, (lm.M, lm.C, lm.K, lm.B_u, lm.B_l), strict=True):
        r = rel(x, ref)
        assert r <= rtol, f"{case.name}: {name} differs from linearize's by {r:.3g} (Frobenius, relative)"
        worst = max(worst, r)
    return e, got, worst


@pytest.mark.parametrize("name", list(NAMED))
def test_linear_model_equals_linearize(lin, name):
    case = NAMED[name]()
    e, (M, C, K, Bu, Bl), _ = check_equal_to_linearize(lin, case)
    if name == "general-slack":
        assert not e.active.all() and np.all(Bl[:, ~e.active] == 0.0)


@pytest.mark.parametrize("case", DESIGNS, ids=lambda c: c.name)
def test_linear_model_equals_linearize_on_generated_designs(lin, case):
    check_equal_to_linearize(lin, damped(case, 1e-3 * float(np.mean(case.AE))) if case.N % 2 else case)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(cases(), st.floats(0.0, 2000.0))
def test_linear_model_equals_linearize_on_random_cases(lin, case, c):
    check_equal_to_linearize(lin, damped(case, c))


def test_compiled_linear_model_equals_the_plain_one_to_the_bit(jitted):
    # the same operations in the same order (numba does not reassociate without fastmath)
    for case in [NAMED[n]() for n in NAMED] + DESIGNS[:8]:
        e = eqm.solve(case)
        for a, b in zip(core_model(core_linear, case, e), core_model(jitted[0], case, e), strict=True):
            np.testing.assert_array_equal(b, a)


def qddot_kernel(P, y):
    """q'' along the nonlinear motion at y from the kernel's RHS (kernel.rhs_numba), as
    coords.qddot gives it from the model's: d/dt(ω - AΩẑ) = ω̇ + (ω - AΩẑ) × AΩẑ."""
    dy = kernel.rhs_numba(0.0, y, P)
    Om = P[kernel.P_OM]
    W1 = Om * kernel.quat_A(*y[0:4])[:, 2]
    W2 = Om * kernel.quat_A(*y[13:17])[:, 2]
    return np.r_[dy[4:7] + np.cross(y[4:7] - W1, W1), dy[10:13], dy[17:20] + np.cross(y[17:20] - W2, W2)]


def numerical_model(case, e, P, M):
    """K = -M ∂q''/∂q, C = -M ∂q''/∂q' and B_l = M ∂q''/∂l0 at equilibrium by central differences of
    the kernel's RHS (eqs 1-15 on P): none of eqs 30-87 used."""
    scale = np.r_[np.ones(3), np.full(3, e.separation), np.ones(3)]
    zero = np.zeros(9)
    Jq, Jd = np.zeros((9, 9)), np.zeros((9, 9))
    for j in range(9):
        d = np.zeros(9)
        d[j] = 1e-5 * scale[j]
        acc = [qddot_kernel(P, coords.state_from_q(e, case.Omega, s * d, zero)) for s in (1, -1)]
        Jq[:, j] = (acc[0] - acc[1]) / (2 * d[j])
        d *= abs(case.Omega)
        acc = [qddot_kernel(P, coords.state_from_q(e, case.Omega, zero, s * d)) for s in (1, -1)]
        Jd[:, j] = (acc[0] - acc[1]) / (2 * d[j])
    y = coords.state_from_q(e, case.Omega, zero, zero)
    Jl = np.zeros((9, case.N))
    for i in range(case.N):
        o = kernel.P_CAB + kernel.CAB * i + kernel.C_L0
        h = 1e-6 * P[o]
        acc = []
        for s in (1, -1):
            Ps = P.copy()
            Ps[o] += s * h
            acc.append(qddot_kernel(Ps, y))
        Jl[:, i] = (acc[0] - acc[1]) / (2 * h)
    return -M @ Jq, -M @ Jd, M @ Jl


def assert_blocks_close(X, Y, L, rtol, what):
    """Rows mix torques and forces, columns angles and lengths: length columns scaled by L, each
    row group compared with its own largest entry (as tests/test_linear.py)."""
    col = np.r_[np.ones(3), np.full(3, L), np.ones(3)][: X.shape[1]] if X.shape[1] == 9 else np.ones(X.shape[1])
    for rows in (slice(0, 3), slice(3, 6), slice(6, 9)):
        x, y = X[rows] * col, Y[rows] * col
        err = np.abs(x - y).max() / max(np.abs(y).max(), 1e-300)
        assert err <= rtol, f"{what}: rows {rows.start}-{rows.stop - 1} differ by {err:.3g} of their largest entry"


def check_against_central_differences(case, e):
    P = params_of(Model(case))
    M, C, K, Bu, Bl = core_model(core_linear, case, e)
    K_num, C_num, Bl_num = numerical_model(case, e, P, M)
    # central differences: truncation ~ (1e-5)^2, rounding ~ eps / 1e-5 of the forces
    assert_blocks_close(K, K_num, e.separation, 1e-6, f"{case.name}: K")
    assert_blocks_close(C, C_num, e.separation, 1e-6, f"{case.name}: C")
    assert_blocks_close(Bl, Bl_num, e.separation, 1e-6, f"{case.name}: B_l")


@pytest.mark.parametrize("name", ["fig3", "general-damped", "general-slack"])
def test_linear_model_against_central_differences_of_the_kernel_rhs(name):
    case = NAMED[name]()
    check_against_central_differences(case, eqm.solve(case))


def test_linear_model_against_central_differences_on_generated_designs():
    # The kernel's RHS is smooth within the differences' steps (~1e-4 of the lengths) unless a
    # tension-only cable is that close to its kink; those designs are left out here.
    checked = 0
    for case in DESIGNS:
        e = eqm.solve(case)
        if case.tension_only and np.min(np.abs(e.lengths / case.l0 - 1.0)) < 1e-3:
            continue
        check_against_central_differences(damped(case, 1e-3 * float(np.mean(case.AE))), e)
        checked += 1
    assert checked >= 8


@pytest.mark.parametrize("case", DESIGNS[:12], ids=lambda c: c.name)
def test_stiffness_has_the_rigid_turn_about_the_spin_axis_as_null_vector(case):
    # turning the whole system about z costs nothing: (A_e z, z x R_e, B_e z) spans K's null space
    e = eqm.solve(case)
    K = core_model(core_linear, case, e)[2]
    v = np.r_[e.A[:, 2], np.cross([0.0, 0.0, 1.0], e.R), e.B[:, 2]]
    scale = np.abs(K * np.r_[np.ones(3), np.full(3, e.separation), np.ones(3)]).max()
    assert np.abs(K @ v).max() <= 1e-9 * scale * np.abs(v).max()


def test_a_cut_cable_counts_as_one_not_active(lin):
    # The library's linear model knows no cuts; here a cable cut in P carries nothing, exactly as
    # one that is not active at p.
    case = damped(general_case())
    e = eqm.solve(case)
    model = Model(case)
    model.set_cables(0.0, case.l0, np.zeros(4), np.array([True, False, True, True]))
    P, p = params_of(model), np.array(e.p)
    cut = [np.empty(s) for s in ((9, 9), (9, 9), (9, 9), (9, 6), (9, 4))]
    slack = [np.empty(s) for s in ((9, 9), (9, 9), (9, 9), (9, 6), (9, 4))]
    assert lin.linear_model(P, p, np.ones(4), *cut) == lin.LIN_OK
    assert lin.linear_model(params_of(Model(case)), p, np.array([1.0, 0.0, 1.0, 1.0]), *slack) == lin.LIN_OK
    for a, b in zip(cut, slack, strict=True):
        np.testing.assert_array_equal(a, b)
    assert np.all(cut[4][:, 1] == 0.0) and np.abs(cut[2] - core_model(lin, case, e)[2]).max() > 0


def test_linear_model_reports_a_cable_of_zero_length_by_status(lin, fig3):
    # cable 1's ends at one point (b_1 = a_1 - R with the bodies untilted): u_1 = l_1 / L_1 is undefined
    e = eqm.solve(fig3)
    p = np.array(e.p)
    p[0:3] = p[6:9] = 0.0
    P = params_of(Model(fig3))
    o = kernel.P_CAB
    P[o + 3:o + 6] = P[o:o + 3] - p[3:6]
    M, C, K, Bu, Bl = np.empty((9, 9)), np.empty((9, 9)), np.empty((9, 9)), np.empty((9, 6)), np.empty((9, 4))
    assert lin.linear_model(P, p, np.ones(4), M, C, K, Bu, Bl) == lin.LIN_ZERO_LENGTH
    P[o + 3] += 1.0
    assert lin.linear_model(P, p, np.ones(4), M, C, K, Bu, Bl) == lin.LIN_OK
    P[o + kernel.C_L0] = 0.0
    assert lin.linear_model(P, p, np.ones(4), M, C, K, Bu, Bl) == lin.LIN_ZERO_LENGTH


# ---------------------------------------------------------------- 4. invariants
def with_winches(case, rng, t_ref=3.0):
    """A model of case with every cable on a winch (l0 off by ~1 %, payout rates ~5 cm/s either
    way) and cable 1 cut."""
    model = Model(case)
    alive = np.ones(case.N, bool)
    alive[0] = False
    model.set_cables(t_ref, case.l0 * (1 + 0.01 * rng.normal(size=case.N)), 0.05 * rng.normal(size=case.N), alive)
    return model


def random_states(case, e, rng, n):
    """n states about equilibrium, up to ~1 m off: some cables slack, some stretched."""
    for _ in range(n):
        q, qdot = rng.normal(size=9) * 0.05, rng.normal(size=9) * 0.01
        q[3:6] = rng.normal(size=3) * 0.5
        yield coords.state_from_q(e, case.Omega, q, qdot)


def rounding_floors(model, y, cab):
    """The rounding floors of the energy and the winch power [J, W]: the cable lengths L_i are
    rounded differently here and in the library (each by up to ~eps (|R| + |a_i| + |b_i|)), and the strain
    L_i - l0_i, taken between nearly equal numbers, carries that rounding into U (dU/dL = t_e)
    and the power (d/dL of (t + t_e ε / 2) l0dot ~ (AE / l0) (1 + ε) l0dot)."""
    L, _, _, te, _ = model._cable_quantities(y[None], Cables(*(np.asarray(x)[None] for x in cab)))
    dL = 2 * EPS * (np.linalg.norm(y[7:10]) + np.linalg.norm(model.a, axis=1) + np.linalg.norm(model.b, axis=1))
    k = model.AE / cab.l0
    return float(np.sum(np.abs(te[0]) * dL)), float(np.sum(k * (1 + L[0] / cab.l0) * np.abs(cab.l0dot) * dL))


INVARIANT_CASES = {"fig3": lambda: load_case("fig3"), "general-slack-damped": slack_case,
                   "general-damped": lambda: damped(general_case()),
                   **{c.name: (lambda c=c: c) for c in DESIGNS[:8]}}


@pytest.mark.parametrize("name", list(INVARIANT_CASES))
def test_invariants_equal_the_library(inv, name):
    case = INVARIANT_CASES[name]()
    e = eqm.solve(case)
    rng = np.random.default_rng(17)
    model = with_winches(case, rng)
    P = params_of(model)
    out = np.empty(inv.inv_size(case.N))
    worst = np.zeros(3)
    for y in random_states(case, e, rng, 25):
        t = rng.uniform(0.0, 30.0)
        assert inv.invariants(t, y, P, out) == inv.INV_OK
        cab = model.cables_at(t)
        E, H = model.energy(y, cab), model.angular_momentum(t, y)
        W = model.winch_power(y[None], Cables(*(np.asarray(x)[None] for x in cab)))[0]
        fE, fW = rounding_floors(model, y, cab)
        err = np.array([abs(out[inv.INV_ENERGY] - E) / (1e-13 * abs(E) + fE),
                        np.linalg.norm(out[inv.INV_H:inv.INV_H + 3] - H) / (1e-13 * np.linalg.norm(H)),
                        abs(out[inv.INV_WINCH_POWER] - W) / (1e-13 * abs(W) + fW)])
        worst = np.maximum(worst, err)
        np.testing.assert_array_equal(out[inv.INV_L0:], cab.l0)
    assert np.all(worst <= 1.0), f"{name}: energy, H, winch power at {worst} of their tolerances"


def test_compiled_invariants_equal_the_plain_ones_to_the_bit(jitted):
    rng = np.random.default_rng(5)
    for name in ("fig3", "general-slack-damped", DESIGNS[2].name):
        case = INVARIANT_CASES[name]()
        e = eqm.solve(case)
        P = params_of(with_winches(case, rng))
        a, b = np.empty(core_invariants.inv_size(case.N)), np.empty(core_invariants.inv_size(case.N))
        for y in random_states(case, e, rng, 10):
            t = rng.uniform(0.0, 30.0)
            assert core_invariants.invariants(t, y, P, a) == jitted[1].invariants(t, y, P, b) == core_invariants.INV_OK
            np.testing.assert_array_equal(b, a)


def test_invariants_report_a_cable_reeled_to_nothing_and_a_zero_quaternion(inv, fig3):
    e = eqm.solve(fig3)
    model = Model(fig3)
    model.set_cables(0.0, fig3.l0, np.array([0.0, -1.0, 0.0, 0.0]), np.ones(4, bool))
    P = params_of(model)
    y = coords.state_from_q(e, fig3.Omega, np.zeros(9), np.zeros(9))
    out = np.empty(inv.inv_size(4))
    t_zero = fig3.l0[1] / 1.0
    assert inv.invariants(0.5 * t_zero, y, P, out) == inv.INV_OK
    assert inv.invariants(t_zero, y, P, out) == inv.INV_BAD_LENGTH and np.all(np.isnan(out))
    model.set_cables(0.0, fig3.l0, np.array([0.0, -1.0, 0.0, 0.0]), np.array([True, False, True, True]))
    assert inv.invariants(2 * t_zero, y, params_of(model), out) == inv.INV_OK     # cut: it no longer matters
    y[13:17] = 0.0                                                                # no attitude of body 2
    assert inv.invariants(0.0, y, P, out) == inv.INV_BAD_STATE and np.all(np.isnan(out))


def test_energy_balance_along_a_damped_run_with_winches():
    # dE/dt = P_winch - D (docs/winches.md): E(t) - E(0) = ∫ (P_winch - D) dt along a run of the
    # propagator, E and P_winch from invariants(), D (the dampers' power, not an output of the
    # core) from the library, the integral by 8-point Gauss-Legendre on 0.1 s intervals of the
    # dense output. Two-sided cables: no kinks, the integrand is smooth.
    case = damped(general_case(), 2000.0)
    e = eqm.solve(case)
    model = Model(case)
    y0 = coords.state_from_q(e, case.Omega, np.r_[0.01, -0.02, 0.0, -0.3, 0.1, 0.05, 0.0, 0.01, 0.0], np.zeros(9))
    prop = propagator.Propagator(model, 0.0, y0, 1e-12, propagator.tolerance_scale(case, e, y0), compiled=False)
    rates = np.array([0.02, -0.01, 0.03, 0.0])
    prop.set_input(np.zeros(3), np.zeros(3), rates, np.zeros(case.N, bool))
    P = params_of(model)
    t_end = 20.0
    edges = np.linspace(0.0, t_end, 201)
    xg, wg = np.polynomial.legendre.leggauss(8)
    a, b = edges[:-1, None], edges[1:, None]
    tn = (0.5 * (b - a) * xg + 0.5 * (a + b)).ravel()
    wn = (0.5 * (b - a) * wg).ravel()
    times = np.r_[tn, t_end]
    Y = prop.run(times)
    out = np.empty(core_invariants.inv_size(case.N))
    En, Pw = np.empty(len(times)), np.empty(len(times))
    core_invariants.invariants(0.0, y0, P, out)
    E0 = out[core_invariants.INV_ENERGY]
    for j, (t, y) in enumerate(zip(times, Y, strict=True)):
        assert core_invariants.invariants(t, y, P, out) == core_invariants.INV_OK
        En[j], Pw[j] = out[core_invariants.INV_ENERGY], out[core_invariants.INV_WINCH_POWER]
    D = model.dissipation(Y, model.cables_at(times))
    W, Dint = float(np.sum(wn * Pw[:-1])), float(np.sum(wn * D[:-1]))
    assert abs(W) > 1e-3 * E0 and Dint > 1e-3 * E0           # the winches and the dampers do real work
    balance = En[-1] - E0 - (W - Dint)
    # measured 1.6e-13 (rtol 1e-12, quadrature error below that)
    assert abs(balance) <= 1e-11 * (abs(W) + Dint), f"E(end) - E(0) - (W - D) = {balance:.3g} J"


# ---------------------------------------------------------------- 2. the exact zero-order-hold map
STEPS = 10.0 ** np.arange(-4, 2.01, 1)          # 1e-4 s ... 100 s
MAP_CASES = {**{n: NAMED[n] for n in ("fig3", "general-damped", "general-slack")},
             **{c.name: (lambda c=c: damped(c, 1e-3 * float(np.mean(c.AE))) if c.N % 2 else c) for c in DESIGNS}}


PLAIN_MAP_CASES = ("fig3", "general-damped", DESIGNS[10].name)
"""The plain-Python map costs ~0.2 s a call (loops over 24 x 24 matrices): the plain path runs
these, the compiled path every case (the two are bit-equal, test_compiled_linear_map_...)."""


def map_params(names, plain=PLAIN_MAP_CASES):
    return ([pytest.param("compiled", n, id=f"compiled-{n}") for n in names]
            + [pytest.param("plain", n, id=f"plain-{n}") for n in names if n in plain])


def core_of(path, request):
    return core_linear if path == "plain" else request.getfixturevalue("jitted")[0]


@functools.cache
def solved_named(name):
    """(case, equilibrium, linearize's model) of MAP_CASES[name], solved once per session."""
    case = MAP_CASES[name]()
    return (case, *solved(case))


def map_of(lin, M, C, K, Bu, h):
    Phi, Gam = np.empty((18, 18)), np.empty((18, 6))
    assert lin.linear_map(M, C, K, Bu, h, Phi, Gam, np.empty((lin.MAP_WORK, lin.NA, lin.NA))) == lin.LIN_OK
    return Phi, Gam


def augmented(lm, h):
    """h [[F, G], [0, 0]] of the library's first-order form."""
    F, G = lm.state_space()
    Z = np.zeros((24, 24))
    Z[:18, :18], Z[:18, 18:] = h * F, h * G
    return Z


def norm1(Z):
    return float(np.abs(Z).sum(axis=0).max())


@pytest.mark.parametrize("path, name", map_params(list(MAP_CASES)))
def test_expm_equals_scipys(path, name, request):
    # Higham's Padé(13) here, Al-Mohy and Higham's choice of degree and scaling in scipy: both
    # accurate to about eps |Z|_1, the relative condition number of exp at Z being at least |Z|
    # (Van Loan 1977); on the same Z they agree to that (measured up to 2.8 eps |Z|_1).
    from scipy.linalg import expm
    lin = core_of(path, request)
    case, _, lm = solved_named(name)
    W = np.empty((lin.MAP_WORK, lin.NA, lin.NA))
    for h in STEPS:
        Z = augmented(lm, h)
        W[0] = Z
        assert lin.expm(W, lin.NA) == lin.LIN_OK
        assert rel(W[6], expm(Z)) <= max(1e-12, 8 * EPS * norm1(Z)), f"h = {h:g} s"


@pytest.mark.parametrize("path, name", map_params(list(MAP_CASES)))
def test_linear_map_equals_the_library_propagator(path, name, request):
    # The map's input F = [[0, E], [-M⁻¹K, -M⁻¹C]] is formed here by a solve, in the library by
    # np.linalg.inv(M) @ K: the two differ by rounding δF, which exp turns into up to |h δF|_1 of
    # relative difference (the condition number again); so the tolerance is 1e-12 or
    # 16 (|h δF|_1 + eps |hF|_1), the larger (measured up to 7 of the 16). On fig3 it is 1e-12.
    lin = core_of(path, request)
    case, e, lm = solved_named(name)
    M, C, K, Bu, Bl = core_model(lin, case, e)
    X = np.linalg.solve(M, np.c_[K, C, Bu])
    F, G = lm.state_space()
    dF = np.zeros((24, 24))
    dF[9:18, :18], dF[9:18, 18:] = F[9:] + X[:, :18], G[9:] - X[:, 18:]
    for h in STEPS:
        Phi, Gam = map_of(lin, M, C, K, Bu, h)
        ref_Phi, ref_Gam = responses.linear_propagator(lm, h)
        tol = max(1e-12, 16 * (norm1(h * dF) + EPS * norm1(augmented(lm, h))))
        if name == "fig3":
            assert tol == 1e-12
        assert rel(Phi, ref_Phi) <= tol and rel(Gam, ref_Gam) <= tol, f"h = {h:g} s"


def test_linear_map_is_accurate_against_extended_precision():
    # The same functions run as plain Python on numpy's extended precision (x87, 64-bit
    # mantissa) give the map of the same M, C, K, B_u about 2000 times more accurately; the
    # double precision map is within 16 eps |hF|_1 of it (measured up to 5 eps |hF|_1).
    if np.finfo(np.longdouble).eps > 1e-18:
        pytest.skip("numpy's longdouble is not extended precision on this machine")
    lo = np.longdouble
    for name in PLAIN_MAP_CASES:
        case, e, lm = solved_named(name)
        M, C, K, Bu, Bl = core_model(core_linear, case, e)
        Phi_x, Gam_x = np.empty((18, 18), lo), np.empty((18, 6), lo)
        W = np.empty((core_linear.MAP_WORK, core_linear.NA, core_linear.NA), lo)
        for h in STEPS:
            Phi, Gam = map_of(core_linear, M, C, K, Bu, h)
            args = [x.astype(lo) for x in (M, C, K, Bu)]
            assert core_linear.linear_map(*args, lo(h), Phi_x, Gam_x, W) == core_linear.LIN_OK
            tol = 16 * EPS * max(norm1(augmented(lm, h)), 1.0)
            assert rel(Phi, Phi_x.astype(float)) <= tol and rel(Gam, Gam_x.astype(float)) <= tol, f"{name}, h = {h:g}"


@pytest.mark.parametrize("path, name", map_params(["fig3", "general-damped", DESIGNS[10].name, DESIGNS[23].name],
                                                 plain=("fig3",)))
def test_linear_map_obeys_the_semigroup_law(path, name, request):
    # exp(2hZ) = exp(hZ)²: Φ(2h) = Φ(h)², Γ(2h) = Φ(h) Γ(h) + Γ(h); and h = 0 is the identity
    lin = core_of(path, request)
    case, e, lm = solved_named(name)
    M, C, K, Bu, Bl = core_model(lin, case, e)
    Phi0, Gam0 = map_of(lin, M, C, K, Bu, 0.0)
    np.testing.assert_array_equal(Phi0, np.eye(18))
    np.testing.assert_array_equal(Gam0, np.zeros((18, 6)))
    for h in STEPS:
        Phi, Gam = map_of(lin, M, C, K, Bu, h)
        Phi2, Gam2 = map_of(lin, M, C, K, Bu, 2 * h)
        tol = 16 * EPS * max(norm1(augmented(lm, 2 * h)), 1.0)
        assert rel(Phi @ Phi, Phi2) <= tol and rel(Phi @ Gam + Gam, Gam2) <= tol, f"h = {h:g} s"


def test_compiled_linear_map_equals_the_plain_one_to_the_bit(jitted):
    for name in PLAIN_MAP_CASES:
        case, e, _ = solved_named(name)
        M, C, K, Bu, Bl = core_model(core_linear, case, e)
        for h in STEPS[::2]:
            for a, b in zip(map_of(core_linear, M, C, K, Bu, h), map_of(jitted[0], M, C, K, Bu, h), strict=True):
                np.testing.assert_array_equal(b, a)


def test_linear_map_reports_bad_input_by_status(lin, fig3):
    e = eqm.solve(fig3)
    M, C, K, Bu, Bl = core_model(lin, fig3, e)
    Phi, Gam, W = np.empty((18, 18)), np.empty((18, 6)), np.empty((lin.MAP_WORK, lin.NA, lin.NA))
    for h in (np.nan, np.inf, -np.inf):
        assert lin.linear_map(M, C, K, Bu, h, Phi, Gam, W) == lin.LIN_NONFINITE
    with np.errstate(over="ignore", invalid="ignore"):                          # the plain path's numpy scalars
        assert lin.linear_map(M, C, K, Bu, 1e300, Phi, Gam, W) == lin.LIN_NONFINITE     # exp overflows
    singular = M.copy()
    singular[4, 4] = 0.0
    assert lin.linear_map(singular, C, K, Bu, 0.1, Phi, Gam, W) == lin.LIN_SINGULAR
    nan_M = M.copy()
    nan_M[0, 1] = np.nan
    assert lin.linear_map(nan_M, C, K, Bu, 0.1, Phi, Gam, W) != lin.LIN_OK


# ---------------------------------------------------------------- 3. the outputs of a linear state
@pytest.mark.parametrize("name", ["fig3", "general-damped", "general-slack", *[c.name for c in DESIGNS[:8]]])
def test_linear_outputs_equal_the_library(lin, name):
    case, e, lm = solved_named(name)
    P = params_of(Model(case))
    E = kernel.equilibrium_params(e.A, e.B, e.R)
    G, te = np.empty((case.N, 9)), np.empty(case.N)
    assert lin.tension_rows(P, np.array(e.p), e.active.astype(float), G, te) == lin.LIN_OK
    rng = np.random.default_rng(23)
    X = rng.normal(size=(20, 18)) * np.r_[np.full(3, 0.01), np.full(3, 0.1), np.full(3, 0.01), np.full(9, 1e-3)]
    t = np.arange(20.0)
    ref = responses.linear_outputs(lm, t, X[:, :9], X[:, 9:])
    out = np.empty(kernel.OUT_TENSION + case.N)
    # the equilibrium tension te = AE (L - l0) / l0 is taken between nearly equal lengths, here
    # and in the solver, each rounded by ~eps (|R| + |a_i| + |b_i|)
    floor = 2 * EPS * case.k * (e.separation + np.linalg.norm(case.a, axis=1) + np.linalg.norm(case.b, axis=1))
    for j in range(len(t)):
        lin.linear_outputs(t[j], X[j], P, E, G, te, out)
        np.testing.assert_array_equal(out[kernel.OUT_Q:kernel.OUT_Q + 9], X[j, :9])
        np.testing.assert_array_equal(out[kernel.OUT_QDOT:kernel.OUT_QDOT + 9], X[j, 9:])
        assert abs(out[kernel.OUT_SEP] - ref.separation[j]) <= 4 * EPS * ref.separation[j]
        for k, w in ((kernel.OUT_OMEGA1, ref.omega1[j]), (kernel.OUT_OMEGA2, ref.omega2[j])):
            np.testing.assert_allclose(out[k:k + 3], w, rtol=0, atol=4 * EPS * np.abs(w).max())
        tn = out[kernel.OUT_TENSION:kernel.OUT_TENSION + case.N]
        assert np.all(np.abs(tn - ref.tensions[j]) <= 1e-13 * np.abs(ref.tensions[j]) + floor)
        assert np.all(tn[~e.active] == 0.0)


def test_tension_rows_report_a_cable_of_zero_length(lin, fig3):
    e = eqm.solve(fig3)
    p = np.array(e.p)
    p[0:3] = p[6:9] = 0.0
    P = params_of(Model(fig3))
    P[kernel.P_CAB + 3:kernel.P_CAB + 6] = P[kernel.P_CAB:kernel.P_CAB + 3] - p[3:6]
    assert lin.tension_rows(P, p, np.ones(4), np.empty((4, 9)), np.empty(4)) == lin.LIN_ZERO_LENGTH
