"""Heavy cables (issue 21, docs/cables.md) in the compiled core: the linear model with nodes
(core/linear.heavy_linear_model), the linear outputs at both ends and the deflection
(heavy_tension_rows, linear_outputs), the exact map of any dimension (linear_map), the
nonlinear outputs (kernel.state_outputs' OUT_TENSION_B and OUT_DEFLECTION) and the invariants
with nodes (core/invariants.py): each held to the library (linear._linearize_heavy,
responses.linear_outputs and linear_propagator, responses.nonlinear_outputs, nonlinear.Model)
on fig3 and generated designs, as plain Python and compiled by numba, and checked once more
independently (K, C and B_l against central differences of the kernel's heavy RHS, a cut
included; energy and angular momentum held along an undamped run)."""


import numpy as np
import pytest
from test_heavy import heavy, heavy_corpus

from cablestation import coords, linear, propagator, responses
from cablestation import equilibrium as eqm
from cablestation.caseio import load_case
from cablestation.core import invariants as core_invariants
from cablestation.core import kernel
from cablestation.core import linear as core_linear
from cablestation.nonlinear import Cables, Model, node_slices

EPS = np.finfo(float).eps
FIG3 = load_case("fig3")
CORPUS = heavy_corpus(6, seed=21)
NAMED = {"fig3-1kg-20": lambda: heavy(FIG3, 1.0, 20), "fig3-200kg-7": lambda: heavy(FIG3, 200.0, 7),
         "fig3-1kg-5": lambda: heavy(FIG3, 1.0, 5),
         "fig3-mixed-damped": lambda: heavy(FIG3, np.array([1.0, 0.0, 2.0, 1.0]), np.array([20, 5, 7, 3]),
                                            damping=np.array([100.0, 0.0, 50.0, 20.0]), name="fig3-mixed-damped"),
         **{c.name: (lambda c=c: c) for c in CORPUS}}
_SOLVED = {}


def solved(name):
    """(case, equilibrium, the library's linear model, P) of NAMED[name], once per session."""
    if name not in _SOLVED:
        case = NAMED[name]()
        e = eqm.solve(case)
        _SOLVED[name] = case, e, linear.linearize(case, e), params_of(Model(case))
    return _SOLVED[name]


def params_of(model):
    """The kernel's P of a model, chain block filled, with its current inputs (as the propagator builds it)."""
    m = model
    return kernel.params(m.Omega, m.m, m.tension_only, m.damped, m.I1, m.I2, m.T_ext, m.a, m.b, m.AE, m.l0, m.c,
                         m.l0dot, m.alive, m.t_ref, chain=propagator.chain_params(m))


def compile_core():
    pytest.importorskip("numba", reason="the compiled core needs numba")
    from cablestation import compiled

    core = compiled.core()
    return core.linear, core.invariants


# The compiled variants are slow tests: numba compiles the heavy functions in-process, and the
# default run holds the same source compiled natively through the FMU (test_fmu_heavy.py).
COMPILED = pytest.param("compiled", marks=pytest.mark.slow)


@pytest.fixture(scope="module")
def jitted():
    return compile_core()


def core_model(lin, P, e, dim, N):
    arrays = [np.empty((dim, dim)), np.empty((dim, dim)), np.empty((dim, dim)), np.empty((dim, 6)), np.empty((dim, N))]
    status = lin.heavy_linear_model(P, np.array(e.p), np.ravel(e.nodes), e.segment_tensions, *arrays)
    assert status == lin.LIN_OK
    return arrays


# ---------------------------------------------------------------- 1. M, C, K, B_u, B_l
@pytest.mark.parametrize("name", list(NAMED))
def test_heavy_linear_model_equals_the_librarys(name):
    # The same sums in another order (the library's einsum over segments): measured up to
    # 1.1e-14 of a matrix's largest entry (K of fig3-mixed-damped).
    case, e, lm, P = solved(name)
    got = core_model(core_linear, P, e, lm.dim, case.N)
    for what, x, ref in zip(("M", "C", "K", "B_u", "B_l"), got, (lm.M, lm.C, lm.K, lm.B_u, lm.B_l), strict=True):
        assert x.shape == ref.shape
        err = np.abs(x - ref).max() / np.abs(ref).max()
        assert err <= 1e-12, f"{name}: {what} differs from _linearize_heavy's by {err:.3g} of its largest entry"


@pytest.mark.slow
def test_the_compiled_heavy_linear_model_equals_the_plain_one_to_the_bit(jitted):
    for name in ("fig3-mixed-damped", CORPUS[0].name, CORPUS[3].name):
        case, e, lm, P = solved(name)
        for a, b in zip(core_model(core_linear, P, e, lm.dim, case.N), core_model(jitted[0], P, e, lm.dim, case.N),
                        strict=True):
            np.testing.assert_array_equal(b, a)


def kernel_acceleration(P, y, V):
    """q'' along the nonlinear motion at y from the kernel's heavy RHS (kernel.rhs_numba): the
    bodies' d/dt(ω - AΩẑ) = ω̇ + (ω - AΩẑ) × AΩẑ (coords.qddot), R̈ and the nodes' ẍ."""
    dy = kernel.rhs_numba(0.0, y, P)
    Om = P[kernel.P_OM]
    W1 = Om * kernel.quat_A(*y[0:4])[:, 2]
    W2 = Om * kernel.quat_A(*y[13:17])[:, 2]
    return np.r_[dy[4:7] + np.cross(y[4:7] - W1, W1), dy[10:13], dy[17:20] + np.cross(y[17:20] - W2, W2), dy[V]]


def numerical_model(case, e, P, M):
    """K = -M ∂q''/∂q, C = -M ∂q''/∂q' and B_l = M ∂q''/∂l0 about (q, q') = 0 by central
    differences of the kernel's RHS, Richardson-extrapolated (steps 1e-5 and 5e-6 of each
    coordinate's size, 1e-3 and 5e-4 of l0: a node's lateral row of B_l is the difference of two
    near-equal segment forces, whose rounding eps t / δl0 a small step would magnify): none of
    the linear model's formulas used."""
    d = len(M)
    _, V = node_slices((d - 9) // 3)
    size = np.r_[np.ones(3), np.full(3, e.separation), np.ones(3), np.full(d - 9, e.separation)]
    zero = np.zeros(d)

    def central(k, h, rates):
        dq = np.zeros(d)
        dq[k] = h * size[k] * (abs(case.Omega) if rates else 1.0)
        pair = [kernel_acceleration(P, coords.state_from_q(e, case.Omega, *((zero, s * dq) if rates else (s * dq,
                                                                                                         zero))), V)
                for s in (1, -1)]
        return (pair[0] - pair[1]) / (2 * dq[k])

    Jq, Jd = np.empty((d, d)), np.empty((d, d))
    for k in range(d):
        Jq[:, k] = (4 * central(k, 5e-6, False) - central(k, 1e-5, False)) / 3
        Jd[:, k] = (4 * central(k, 5e-6, True) - central(k, 1e-5, True)) / 3
    y = coords.state_from_q(e, case.Omega, zero, zero)
    Jl = np.empty((d, case.N))
    for i in range(case.N):
        o = kernel.P_CAB + kernel.CAB * i + kernel.C_L0
        acc = []
        for h in (1e-3, 5e-4):
            pair = []
            for s in (1, -1):
                Ps = P.copy()
                Ps[o] += s * h * P[o]
                pair.append(kernel_acceleration(Ps, y, V))
            acc.append((pair[0] - pair[1]) / (2 * h * P[o]))
        Jl[:, i] = (4 * acc[1] - acc[0]) / 3
    return -M @ Jq, -M @ Jd, M @ Jl, size


def assert_rows_close(X, Y, col, rtol, what):
    """Each row against its own largest entry, columns scaled by col (lengths in units of |R_e|)."""
    x, y = X * col, Y * col
    err = np.max(np.abs(x - y) / (np.abs(y).max(axis=1, keepdims=True) + 1e-300))
    assert err <= rtol, f"{what}: a row differs by {err:.3g} of its largest entry"


@pytest.mark.parametrize("cut", [False, True], ids=["taut", "cable-2-cut"])
def test_heavy_linear_model_against_central_differences_of_the_kernel_rhs(cut):
    # fig3 with damped 1 kg cables of 5 segments (dim 57); with cable 2 cut in P its first
    # segment carries nothing, here and in the RHS (the state is then not at rest, but K and C
    # are the RHS's derivatives about (q, q') = 0 all the same: nothing in them assumes the
    # balance of forces). Each row within 1e-7 of its largest entry (measured: B_l 7e-8 in the
    # nodes' lateral rows, the differences' rounding).
    case = heavy(FIG3, 1.0, 5, damping=np.array([30.0, 50.0, 70.0, 90.0]))
    e = eqm.solve(case)
    model = Model(case)
    if cut:
        model.set_cables(0.0, case.l0, np.zeros(4), np.array([True, False, True, True]))
    P = params_of(model)
    M, C, K, Bu, Bl = core_model(core_linear, P, e, 9 + 3 * len(e.nodes), case.N)
    K_num, C_num, Bl_num, size = numerical_model(case, e, P, M)
    assert_rows_close(K, K_num, size, 1e-7, "K")
    assert_rows_close(C, C_num, size, 1e-7, "C")
    assert_rows_close(Bl, Bl_num, np.ones(case.N), 1e-7, "B_l")
    if cut:
        assert np.abs(Bl[:, 1]).max() > 0           # its other segments still carry


def test_heavy_linear_model_reports_a_segment_without_length_by_status():
    case, e, lm, P = solved("fig3-1kg-5")
    d = lm.dim
    arrays = [np.empty((d, d)), np.empty((d, d)), np.empty((d, d)), np.empty((d, 6)), np.empty((d, case.N))]
    X = np.ravel(e.nodes).copy()
    X[3:6] = X[0:3]                                 # cable 1's nodes 1 and 2 at one point
    assert core_linear.heavy_linear_model(P, np.array(e.p), X, e.segment_tensions, *arrays) == \
        core_linear.LIN_ZERO_LENGTH
    P0 = P.copy()
    P0[kernel.P_CAB + kernel.C_L0] = 0.0
    assert core_linear.heavy_linear_model(P0, np.array(e.p), np.ravel(e.nodes), e.segment_tensions, *arrays) == \
        core_linear.LIN_ZERO_LENGTH


# ---------------------------------------------------------------- 2. the outputs of a linear state
def linear_rows(lin, case, e, P, dim):
    rows = lin.heavy_rows_size(case.N, len(e.nodes))
    G, te = np.empty((rows, dim)), np.empty(rows)
    assert lin.heavy_tension_rows(P, np.array(e.p), np.ravel(e.nodes), e.segment_tensions, G, te) == lin.LIN_OK
    return G, te


@pytest.mark.parametrize("path", ["plain", COMPILED])
@pytest.mark.parametrize("name", ["fig3-1kg-20", "fig3-mixed-damped", CORPUS[1].name, CORPUS[4].name])
def test_heavy_linear_outputs_equal_the_librarys(path, name, request):
    # responses.linear_outputs: LinearModel.tensions, end_tensions and deflections. The
    # equilibrium tensions are the solver's in both; the first-order terms are the same sums
    # in another order (measured up to 2e-16 of the largest tension and 5e-16 m of deflection).
    lin = core_linear if path == "plain" else request.getfixturevalue("jitted")[0]
    case, e, lm, P = solved(name)
    d, N = lm.dim, case.N
    G, te = linear_rows(lin, case, e, P, d)
    rng = np.random.default_rng(23)
    scale = np.r_[np.full(3, 0.01), np.full(3, 0.1), np.full(3, 0.01), np.full(d - 9, 0.05)]
    X = rng.normal(size=(12, 2 * d)) * np.r_[scale, 0.1 * scale]
    ref = responses.linear_outputs(lm, np.zeros(12), X[:, :d], X[:, d:])
    E = kernel.equilibrium_params(e.A, e.B, e.R)
    out = np.empty(kernel.out_size(N))
    tmax = np.abs(ref.tensions).max()
    for j in range(len(X)):
        lin.linear_outputs(0.0, X[j], P, E, G, te, out)
        np.testing.assert_array_equal(out[kernel.OUT_Q:kernel.OUT_Q + 9], X[j, :9])
        np.testing.assert_array_equal(out[kernel.OUT_QDOT:kernel.OUT_QDOT + 9], X[j, d:d + 9])
        assert abs(out[kernel.OUT_SEP] - ref.separation[j]) <= 4 * EPS * ref.separation[j]
        for k, w in ((kernel.OUT_OMEGA1, ref.omega1[j]), (kernel.OUT_OMEGA2, ref.omega2[j])):
            np.testing.assert_allclose(out[k:k + 3], w, rtol=0, atol=4 * EPS * np.abs(w).max())
        for k, want in ((kernel.OUT_TENSION, ref.tensions[j]), (kernel.OUT_TENSION_B(N), ref.tensions_b[j])):
            np.testing.assert_allclose(out[k:k + N], want, rtol=0, atol=1e-13 * tmax)
        np.testing.assert_allclose(out[kernel.OUT_DEFLECTION(N):kernel.out_size(N)], ref.deflection[j], rtol=0,
                                   atol=1e-13 * np.abs(ref.deflection).max())
    assert np.any(ref.tensions != ref.tensions_b) and np.abs(ref.deflection).max() > 0    # all three are read


def test_a_short_out_gets_the_tensions_at_body_1s_ends_only_and_massless_cables_their_tension_twice():
    # an out of OUT_TENSION + N numbers (the FMU's buffer before the new slots) is filled as
    # before; with out_size(N) a massless case's body-2 tensions are its tensions, its deflections 0
    case, e, lm, P = solved("fig3-mixed-damped")
    G, te = linear_rows(core_linear, case, e, P, lm.dim)
    x = np.random.default_rng(2).normal(size=2 * lm.dim) * 1e-3
    E = kernel.equilibrium_params(e.A, e.B, e.R)
    full, short = np.full(kernel.out_size(4), np.nan), np.full(kernel.OUT_TENSION + 4, np.nan)
    core_linear.linear_outputs(0.0, x, P, E, G, te, full)
    core_linear.linear_outputs(0.0, x, P, E, G, te, short)
    np.testing.assert_array_equal(short, full[:len(short)])
    e0 = eqm.solve(FIG3)
    P0 = params_of(Model(FIG3))
    G0, te0 = np.empty((4, 9)), np.empty(4)
    assert core_linear.tension_rows(P0, np.array(e0.p), e0.active.astype(float), G0, te0) == core_linear.LIN_OK
    E0 = kernel.equilibrium_params(e0.A, e0.B, e0.R)
    core_linear.linear_outputs(0.0, x[:18], P0, E0, G0, te0, full)
    core_linear.linear_outputs(0.0, x[:18], P0, E0, G0, te0, short)
    np.testing.assert_array_equal(short, full[:len(short)])
    np.testing.assert_array_equal(full[kernel.OUT_TENSION_B(4):kernel.OUT_DEFLECTION(4)], short[kernel.OUT_TENSION:])
    assert np.all(full[kernel.OUT_DEFLECTION(4):] == 0.0)


# ---------------------------------------------------------------- 3. the exact map with nodes
def test_heavy_linear_map_equals_the_library_propagator_and_obeys_the_semigroup_law(jitted):
    # fig3 with 1 kg cables of 5 segments, dim 57 (a 120 x 120 exponential: compiled only, the
    # plain path is the same code, held bit-equal on the massless map by test_core_linear).
    # The chains' stiff segments make |hZ|_1 large (2e3 at h = 1 ms, 2e6 at 1 s), and exp's
    # relative condition number is at least that (Van Loan 1977): the core and scipy, each
    # accurate to about eps |hZ|_1, agree to 1e-12 only at small steps (measured 2.6e-14 at 1 ms,
    # 1.4e-12 at 0.1 s, 5.3e-11 at 1 s, as scipy's expm on the core's own Z does), and to
    # 16 (|h δF|_1 + eps |hZ|_1) beyond, δF the rounding of -M⁻¹[K, C] (a solve here, the node
    # block's inverse there); the semigroup law Φ(2h) = Φ(h)² holds to 16 eps (measured 4e-16).
    lin = jitted[0]
    case, e, lm, P = solved("fig3-1kg-5")
    d = lm.dim
    M, C, K, Bu, Bl = core_model(lin, P, e, d, case.N)
    F, Gu = lm.state_space()
    X = np.linalg.solve(M, np.c_[K, C, Bu])
    dF = np.abs(np.c_[F[d:] + X[:, :2 * d], Gu[d:] - X[:, 2 * d:]]).sum(axis=0).max()
    na = 2 * d + 6
    assert core_linear.map_work_size(d) == lin.MAP_WORK * na * na
    W = np.empty(core_linear.map_work_size(d)).reshape(lin.MAP_WORK, na, na)
    Phi, Gam = np.empty((2 * d, 2 * d)), np.empty((2 * d, 6))
    Phi2, Gam2 = np.empty((2 * d, 2 * d)), np.empty((2 * d, 6))
    for h in (1e-3, 0.1, 1.0, 10.0):
        assert lin.linear_map(M, C, K, Bu, h, Phi, Gam, W) == lin.LIN_OK
        assert lin.linear_map(M, C, K, Bu, 2 * h, Phi2, Gam2, W) == lin.LIN_OK
        ref_Phi, ref_Gam = responses.linear_propagator(lm, h)
        hZ = h * np.abs(np.c_[F, Gu]).sum(axis=0).max()
        tol = 1e-12 if h <= 1e-3 else 16 * (h * dF + EPS * hZ)
        for x, ref in ((Phi, ref_Phi), (Gam, ref_Gam)):
            r = np.linalg.norm(x - ref) / np.linalg.norm(ref)
            assert r <= tol, f"h = {h:g} s: {r:.3g} > {tol:.3g}"
        assert np.linalg.norm(Phi @ Phi - Phi2) <= 16 * EPS * np.linalg.norm(Phi2)
        assert np.linalg.norm(Phi @ Gam + Gam - Gam2) <= 16 * EPS * np.linalg.norm(Gam2)


# ---------------------------------------------------------------- 4. outputs of a nonlinear state
def outputs_of(p, E, t, Y, size):
    """kernel.state_outputs of states Y at times t on p's path (its P, its inputs); p is left at
    the last of them."""
    got = np.empty((len(Y), size))
    for i, y in enumerate(Y):
        p.restart(t[i], y)
        p.state_outputs(E, got[i])
    return got


def nonlinear_want(model, e, t, Y):
    r = responses.nonlinear_outputs(model, e, t, Y, invariants=False)
    return np.column_stack([r.q[:, :9], r.qdot[:, :9], r.separation, r.omega1, r.omega2, r.tensions,
                            r.tensions_b, r.deflection])


@pytest.fixture(scope="module")
def cut_run():
    """A kicked run of fig3 with damped heavy cables of mixed segments (one massless), cable 1
    cut at 0.3 s, on the compiled path (the plain path takes ~1 min over these stiff chains):
    (case, e, times and states before the cut, after it)."""
    pytest.importorskip("numba", reason="the run uses the compiled path")
    case = NAMED["fig3-mixed-damped"]()
    e = eqm.solve(case)
    qd = np.r_[0.01, 0.01, 0.01, 0.0, 0.02, 0.0, -0.01, -0.01, -0.01]
    y0 = coords.state_from_q(e, case.Omega, np.r_[0, 0, 0, 0.05, 0, 0, 0, 0, 0], qd)
    p = propagator.Propagator(Model(case), 0.0, y0, 1e-10, propagator.tolerance_scale(case, e, y0), compiled=True)
    t1, t2 = np.linspace(0.1, 0.3, 4), np.linspace(0.35, 0.8, 5)
    before = p.run(t1)
    p.set_input(np.zeros(3), np.zeros(3), None, np.r_[True, np.zeros(case.N - 1, bool)])
    return case, e, t1, before, t2, p.run(t2)


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=pytest.mark.slow)], ids=["plain", "compiled"])
def test_state_outputs_equal_the_librarys_before_and_after_a_cut(cut_run, compiled):
    # responses.nonlinear_outputs: the tensions at both ends (Model.cable_tensions,
    # end_tensions) and the deflections (Model.deflections), each column within 1e-12 of its
    # largest size (measured up to 3e-15).
    case, e, t1, before, t2, after = cut_run
    N = case.N
    model = Model(case)
    p = propagator.Propagator(model, 0.0, before[0], 1e-10, np.ones(model.size), compiled=compiled)
    assert p.compiled == compiled
    E = kernel.equilibrium_params(e.A, e.B, e.R)
    got1 = outputs_of(p, E, t1, before, kernel.out_size(N))
    want1 = nonlinear_want(model, e, t1, before)
    p.set_input(np.zeros(3), np.zeros(3), None, np.r_[True, np.zeros(N - 1, bool)])
    got2 = outputs_of(p, E, t2, after, kernel.out_size(N))
    want2 = nonlinear_want(model, e, t2, after)
    got, want = np.vstack([got1, got2]), np.vstack([want1, want2])
    scale = np.abs(want).max(axis=0) + 1e-300
    np.testing.assert_array_less(np.abs(got - want) / scale, 1e-12)
    assert np.all(got1[:, kernel.OUT_TENSION] > 0.0) and np.all(got2[:, kernel.OUT_TENSION] == 0.0)   # the cut
    assert np.any(got[:, kernel.OUT_TENSION] != got[:, kernel.OUT_TENSION_B(N)])     # the two ends differ
    np.testing.assert_array_equal(got[:, kernel.OUT_TENSION_B(N) + 1], got[:, kernel.OUT_TENSION + 1])  # massless
    assert np.all(got[:, kernel.OUT_DEFLECTION(N) + 1] == 0.0)
    assert np.all(got[:, kernel.OUT_DEFLECTION(N) + np.r_[0, 2, 3]] > 0)


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=pytest.mark.slow)], ids=["plain", "compiled"])
def test_state_outputs_of_a_massless_case_fill_the_new_slots_and_keep_the_old_bits(compiled):
    e = eqm.solve(FIG3)
    model = Model(FIG3)
    rng = np.random.default_rng(4)
    p = propagator.Propagator(model, 0.0, coords.state_from_q(e, FIG3.Omega, np.zeros(9), np.zeros(9)), 1e-10,
                              np.ones(20), compiled=compiled)
    E = kernel.equilibrium_params(e.A, e.B, e.R)
    full, short = np.empty(kernel.out_size(4)), np.empty(kernel.OUT_TENSION + 4)
    for _ in range(5):
        q, qd = rng.normal(size=9) * 0.05, rng.normal(size=9) * 0.01
        q[3:6] = rng.normal(size=3) * 0.5
        p.restart(0.0, coords.state_from_q(e, FIG3.Omega, q, qd))
        p.state_outputs(E, full)
        p.state_outputs(E, short)
        np.testing.assert_array_equal(full[:len(short)], short)
        np.testing.assert_array_equal(full[kernel.OUT_TENSION_B(4):kernel.OUT_DEFLECTION(4)],
                                      short[kernel.OUT_TENSION:])
        assert np.all(full[kernel.OUT_DEFLECTION(4):] == 0.0)


# ---------------------------------------------------------------- 5. invariants with nodes
def with_winches(case, rng, t_ref=0.2):
    """A model of case with every cable on a winch (l0 off by ~1e-4, payout rates ~5 cm/s either
    way) and cable 1 cut."""
    model = Model(case)
    alive = np.ones(case.N, bool)
    alive[0] = False
    model.set_cables(t_ref, case.l0 * (1 + 1e-4 * rng.normal(size=case.N)), 0.05 * rng.normal(size=case.N), alive)
    return model


def random_heavy_states(case, e, rng, n):
    """n states about equilibrium with the nodes moved (up to ~1 % of the separation) and moving."""
    d = 9 + 3 * len(e.nodes)
    for _ in range(n):
        q = rng.normal(size=d) * np.r_[np.full(3, 0.01), np.full(3, 0.1), np.full(3, 0.01),
                                       np.full(d - 9, 1e-3 * e.separation)]
        yield coords.state_from_q(e, case.Omega, q, rng.normal(size=d) * 0.01)


def invariant_floors(model, y, cab):
    """The rounding floors of the energy and the winch power [J, W]: each segment's length L_s
    is rounded differently here and in the library (by up to ~eps of the points' distances
    from the centre), and the strain L_s - l0_s, taken between nearly equal numbers, carries
    that into U (dU/dL = t_e) and the power (~ (AE / l0_s)(1 + L_s / l0_s) l0dot_s per unit L)."""
    L, _, _, te, seg = model._cable_quantities(y[None], Cables(*(np.asarray(x)[None] for x in cab)))
    reach = np.linalg.norm(y[7:10]) + np.abs(y[node_slices(model.chains.n)[0]]).max() + np.abs(model.a).max() + \
        np.abs(model.b).max()
    dL = 8 * EPS * reach
    AE = model._segments[0]
    return (float(np.sum(np.abs(te[0])) * dL),
            float(np.sum(AE / seg.l0[0] * (1 + L[0] / seg.l0[0]) * np.abs(seg.l0dot[0])) * dL))


@pytest.mark.parametrize("path", ["plain", COMPILED])
@pytest.mark.parametrize("name", ["fig3-mixed-damped", "fig3-200kg-7", CORPUS[0].name, CORPUS[2].name])
def test_heavy_invariants_equal_the_library(path, name, request):
    inv = core_invariants if path == "plain" else request.getfixturevalue("jitted")[1]
    case, e, _, _ = solved(name)
    rng = np.random.default_rng(17)
    model = with_winches(case, rng)
    P = params_of(model)
    out = np.empty(inv.inv_size(case.N))
    worst = np.zeros(3)
    for y in random_heavy_states(case, e, rng, 12):
        t = rng.uniform(0.0, 1.0)
        assert inv.invariants(t, y, P, out) == inv.INV_OK
        cab = model.cables_at(t)
        E, H = model.energy(y, cab), model.angular_momentum(t, y)
        W = model.winch_power(y[None], Cables(*(np.asarray(x)[None] for x in cab)))[0]
        fE, fW = invariant_floors(model, y, cab)
        err = np.array([abs(out[inv.INV_ENERGY] - E) / (1e-13 * abs(E) + fE),
                        np.linalg.norm(out[inv.INV_H:inv.INV_H + 3] - H) / (1e-13 * np.linalg.norm(H)),
                        abs(out[inv.INV_WINCH_POWER] - W) / (1e-13 * abs(W) + fW)])
        worst = np.maximum(worst, err)
        np.testing.assert_array_equal(out[inv.INV_L0:], cab.l0)
    assert np.all(worst <= 1.0), f"{name}: energy, H, winch power at {worst} of their tolerances"


def test_compiled_heavy_invariants_equal_the_plain_ones_to_the_bit(jitted):
    rng = np.random.default_rng(5)
    for name in ("fig3-mixed-damped", CORPUS[2].name):
        case, e, _, _ = solved(name)
        P = params_of(with_winches(case, rng))
        a, b = np.empty(core_invariants.inv_size(case.N)), np.empty(core_invariants.inv_size(case.N))
        for y in random_heavy_states(case, e, rng, 5):
            t = rng.uniform(0.0, 1.0)
            assert core_invariants.invariants(t, y, P, a) == jitted[1].invariants(t, y, P, b) == core_invariants.INV_OK
            np.testing.assert_array_equal(b, a)


def test_heavy_energy_and_momentum_are_held_along_an_undamped_run():
    # Independent of the library's invariants: the core's energy and inertial H along a kicked
    # compiled run of fig3 with 200 kg cables of 6 segments (undamped, no winch) stay constant
    # to 1e-10 of their size, while the strain energy and the nodes' kinetic energy change.
    pytest.importorskip("numba", reason="the compiled path needs numba")
    case = heavy(FIG3, 200.0, 6)
    e = eqm.solve(case)
    model = Model(case)
    y0 = coords.state_from_q(e, case.Omega, np.r_[0.01, 0, 0, 0.01 * e.separation, 0, 0, 0, 0.005, 0],
                             np.r_[0, 0.002, 0, 0, 0.01, 0, 0, 0, 0])
    p = propagator.Propagator(model, 0.0, y0, 1e-12, propagator.tolerance_scale(case, e, y0), compiled=True)
    t = np.linspace(0.0, 2.0, 11)
    Y = p.run(t)
    P = params_of(model)
    out = np.empty((len(t), core_invariants.inv_size(case.N)))
    for j in range(len(t)):
        assert core_invariants.invariants(t[j], Y[j], P, out[j]) == core_invariants.INV_OK
    E, H = out[:, core_invariants.INV_ENERGY], out[:, core_invariants.INV_H:core_invariants.INV_H + 3]
    assert np.abs(E - E[0]).max() <= 1e-10 * abs(E[0])
    assert np.abs(H - H[0]).max() <= 1e-10 * np.linalg.norm(H[0])
    assert np.ptp(model.strain_energy(Y)) > 1e3 * 1e-10 * abs(E[0])
    assert np.all(out[:, core_invariants.INV_WINCH_POWER] == 0.0)


def test_heavy_invariants_report_a_segment_reeled_to_nothing_and_a_zero_quaternion():
    case, e, _, _ = solved("fig3-1kg-5")
    model = Model(case)
    model.set_cables(0.0, case.l0, np.array([0.0, -1.0, 0.0, 0.0]), np.ones(4, bool))
    P = params_of(model)
    y = coords.state_from_q(e, case.Omega, np.zeros(9), np.zeros(9))
    out = np.empty(core_invariants.inv_size(4))
    t_zero = case.l0[1] / 1.0
    assert core_invariants.invariants(0.5 * t_zero, y, P, out) == core_invariants.INV_OK
    assert core_invariants.invariants(t_zero, y, P, out) == core_invariants.INV_BAD_LENGTH and np.all(np.isnan(out))
    y[13:17] = 0.0
    assert core_invariants.invariants(0.0, y, P, out) == core_invariants.INV_BAD_STATE and np.all(np.isnan(out))


def test_the_sizes():
    assert kernel.OUT_TENSION_B(4) == kernel.OUT_TENSION + 4 and kernel.OUT_DEFLECTION(4) == kernel.OUT_TENSION + 8
    assert kernel.out_size(4) == kernel.OUT_TENSION + 12
    assert core_linear.heavy_rows_size(4, 16) == 8 + 48
    assert core_linear.map_work_size(9) == core_linear.MAP_WORK * core_linear.NA ** 2
    case, e, lm, P = solved("fig3-1kg-20")
    assert core_linear.heavy_dim(P) == lm.dim == 9 + 3 * len(e.nodes)
