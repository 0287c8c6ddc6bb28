"""core/design.py: the design vector, its checks, the kernel's parameters, the initial state and
the equilibrium, in plain Python and compiled by numba, against the library's statements of the
same ideas (case.validate, kernel.params, equilibrium.solve, coords.state_from_q,
propagator.tolerance_scale)."""

import re
from types import SimpleNamespace

import numpy as np
import pytest
from design_corpus import corpus
from hypothesis import HealthCheck, given, settings
from numpy.testing import assert_allclose

from cablestation import cables, coords, propagator
from cablestation import equilibrium as eqm
from cablestation.case import Body, validate
from cablestation.core import design as D
from cablestation.core import kernel
from cablestation.nonlinear import SLICES, Model

from conftest import cases, general_case


def jitted_copy():
    """The compiled core's design module (cablestation.compiled.core: every core function
    compiled by numba, as the native build compiles them)."""
    pytest.importorskip("numba", reason="the compiled core needs numba")
    from cablestation import compiled

    return compiled.core().design


@pytest.fixture(scope="module")
def jit():
    return jitted_copy()


@pytest.fixture(params=["python", "numba"])
def core(request):
    return D if request.param == "python" else request.getfixturevalue("jit")


def designs(size=24, seed=7):
    return corpus(size, seed=seed)


# ---------------------------------------------------------------- layout
def test_design_vector_holds_the_case_by_named_offsets(fig3):
    d = D.design_from_case(fig3)
    names = D.field_names(fig3.N)
    assert len(d) == D.design_size(fig3.N) == len(names) == D.D_CAB + D.DCAB * 4
    assert d[D.D_OMEGA] == fig3.Omega and names[D.D_OMEGA] == "spin_rate"
    assert d[D.D_M2] == fig3.body2.mass and names[D.D_M2] == "body2.mass"
    assert_allclose(d[D.D_I1:D.D_I1 + 9].reshape(3, 3), fig3.body1.inertia, rtol=0)
    assert names[D.D_I1 + 5] == "body1.inertia[2,3]"
    o = D.D_CAB + 2 * D.DCAB
    assert_allclose(d[o + D.DC_B:o + D.DC_B + 3], fig3.b[2], rtol=0)
    assert d[o + D.DC_L0] == fig3.l0[2] and names[o + D.DC_L0] == "cable[3].l0"
    assert names[o + D.DC_A + 1] == "cable[3].a[2]" and d[D.D_TENSION_ONLY] == 1.0


def test_state_offsets_are_the_nonlinear_layout():
    assert (D.Y_Q1, D.Y_W1, D.Y_R, D.Y_RDOT, D.Y_Q2, D.Y_W2, D.Y_SIZE) == (
        SLICES.quat1.start, SLICES.omega1.start, SLICES.R.start, SLICES.Rdot.start, SLICES.quat2.start,
        SLICES.omega2.start, SLICES.size)


def test_shared_constants_are_the_librarys():
    assert D.AMPLITUDE_FLOOR == propagator.AMPLITUDE_FLOOR
    assert (D.FLOOR_FACTOR, D.MAX_ANGLE_STEP, D.DESIGN_ANGLE, D.CONTINUATION_STRAIN) == (
        eqm.FLOOR_FACTOR, eqm.MAX_ANGLE_STEP, eqm.DESIGN_ANGLE, eqm.CONTINUATION_STRAIN)
    assert (D.CRAWL_FIRST, D.CRAWL_SPAN, D.CRAWL_FACTOR) == eqm.CRAWL
    assert D.Y_INDEX == eqm.Y_INDEX


# ---------------------------------------------------------------- small linear algebra
def test_linear_algebra_against_numpy(core):
    rng = np.random.default_rng(3)
    for _ in range(20):
        n, m = int(rng.integers(1, 9)), int(rng.integers(1, 4))
        M, X = rng.normal(size=(n, n)), rng.normal(size=(n, m))
        Y = X.copy()
        assert core.gauss_solve(M.copy(), Y, n, m) == 0
        assert_allclose(Y, np.linalg.solve(M, X), rtol=1e-10, atol=1e-10 * np.abs(Y).max())
        rows, cols = n + int(rng.integers(0, 4)), n
        J, g, x = rng.normal(size=(rows, cols)), rng.normal(size=rows), np.zeros(cols)
        assert core.lstsq(J.copy(), g.copy(), rows, cols, x) == 0
        assert_allclose(x, np.linalg.lstsq(J, g, rcond=None)[0], rtol=1e-10, atol=1e-10 * np.abs(x).max())
        S = rng.normal(size=(3, 3)) * 10.0 ** rng.uniform(-3, 6)
        S = S + S.T
        w = np.zeros(3)
        core.sym_eigvals3(S.copy(), w)
        assert_allclose(w, np.linalg.eigvalsh(S), rtol=1e-13, atol=1e-14 * np.abs(S).max())
    singular = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 0.0]])
    assert core.gauss_solve(singular.copy(), np.eye(3), 3, 3) == 1
    assert core.lstsq(singular[:, :2].copy() * [1, 0], np.ones(3), 3, 2, np.zeros(2)) == 1


# ---------------------------------------------------------------- checks
def _ns(d, n):
    """The object case.validate reads, holding design d as a Case would (unvalidated)."""
    cab = d[D.D_CAB:].reshape(n, D.DCAB)
    return SimpleNamespace(body1=Body(d[D.D_M1], d[D.D_I1:D.D_I1 + 9].reshape(3, 3)),
                           body2=Body(d[D.D_M2], d[D.D_I2:D.D_I2 + 9].reshape(3, 3)), Omega=d[D.D_OMEGA],
                           a=cab[:, 0:3], b=cab[:, 3:6], AE=cab[:, D.DC_AE], l0=cab[:, D.DC_L0],
                           damping=cab[:, D.DC_C], scenarios={})


NUMBER = re.compile(r"[-+]?(?:nan|inf|(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?)", re.I)


def _key(message):
    """(field, reason, numbers) of a problem message: the reason is the text with its numbers and
    lists masked and without the value after ", got"; a non-finite entry is keyed by its array
    (case.validate names the array, design.validate the entry, as the FMU names it)."""
    field, rest = message.split(": ", 1)
    if "must be finite" in rest:
        return re.sub(r"\[[^\]]*\]", "", field), "finite", ()
    reason = rest.split(", got")[0]
    numbers = () if ", got" in rest and "symmetric" in rest else tuple(float(x) for x in NUMBER.findall(rest))
    return field, NUMBER.sub("#", re.sub(r"\[[-+.\deE, ]*\]", "#", reason)), numbers


def _same_problems(core, d, n, rows=40):
    problems = np.full((rows, D.PROBLEM_SIZE), np.nan)
    count = core.validate(d, n, problems)
    names = D.field_names(n)
    mine = []
    for row in problems[:min(count, rows)]:
        k = _key(D.problem_text(row, names))
        if not mine or mine[-1] != k or k[1] != "finite":      # case.validate: one line per array
            mine.append(k)
    theirs = [_key(m) for m in validate(_ns(d, n))]
    assert [k[:2] for k in mine] == [k[:2] for k in theirs], (mine, theirs)
    for a, b in zip(mine, theirs, strict=True):
        assert_allclose(a[2], b[2], rtol=1e-12, atol=1e-12 * max(np.abs(b[2]).max(initial=0), 1e-300))
    return count, [D.problem_text(row, names) for row in problems[:min(count, rows)]]


def _corruptions(n):
    """Single faults of a design of n cables: (description, function d -> None)."""
    cab = D.D_CAB + D.DCAB * (n - 1)

    def put(offset, value):
        return lambda d: d.__setitem__(offset, value)

    def inertia(o, M):
        return lambda d: d.__setitem__(slice(o, o + 9), np.ravel(M))

    return [
        ("mass 0", put(D.D_M1, 0.0)), ("mass < 0", put(D.D_M2, -3.0)), ("mass nan", put(D.D_M1, np.nan)),
        ("inertia inf", put(D.D_I1 + 4, np.inf)), ("inertia nan twice", lambda d: d.__setitem__(
            [D.D_I2 + 1, D.D_I2 + 7], np.nan)),
        ("asymmetric", put(D.D_I2 + 5, 1.0e3)),
        ("indefinite", inertia(D.D_I1, np.diag([-1.0, 2.0, 2.5]))),
        ("triangle", inertia(D.D_I2, np.diag([1.0, 1.0, 3.0]))),
        ("spin 0", put(D.D_OMEGA, 0.0)), ("spin nan", put(D.D_OMEGA, np.nan)),
        ("a nan", put(D.D_CAB + D.DC_A + 2, np.nan)), ("b inf", put(cab + D.DC_B, -np.inf)),
        ("AE 0", put(cab + D.DC_AE, 0.0)), ("AE < 0", put(D.D_CAB + D.DC_AE, -5.0)),
        ("AE nan", put(cab + D.DC_AE, np.nan)), ("l0 < 0", put(cab + D.DC_L0, -1.0)),
        ("l0 nan", put(D.D_CAB + D.DC_L0, np.nan)), ("damping < 0", put(cab + D.DC_C, -2.0)),
        ("damping nan", put(D.D_CAB + D.DC_C, np.nan)),
        ("backwards", lambda d: d.__setitem__(slice(D.D_CAB + D.DC_B, None, D.DCAB), 1e4)),
    ]


def _base_designs(fig3):
    return [D.design_from_case(c) for c in [fig3, general_case(), *designs(6)]]


def test_good_designs_have_no_problems(core, fig3):
    for c in [fig3, general_case(True), *designs(30, seed=11)]:
        problems = np.zeros((4, D.PROBLEM_SIZE))
        assert core.validate(D.design_from_case(c), c.N, problems) == 0, c.name


def test_each_fault_alone_is_named_as_case_validate_names_it(core, fig3):
    for d0 in _base_designs(fig3):
        n = (len(d0) - D.D_CAB) // D.DCAB
        for what, fault in _corruptions(n):
            d = d0.copy()
            fault(d)
            count, texts = _same_problems(core, d, n)
            assert count >= 1, what


def test_several_faults_at_once_are_all_named_in_order(core, fig3):
    rng = np.random.default_rng(5)
    for d0 in _base_designs(fig3):
        n = (len(d0) - D.D_CAB) // D.DCAB
        faults = _corruptions(n)
        for _ in range(12):
            d = d0.copy()
            for j in rng.choice(len(faults), size=int(rng.integers(2, 6)), replace=False):
                faults[j][1](d)
            _same_problems(core, d, n)


def test_the_cables_own_checks_and_their_words(core):
    # Two cables along x: cable 2 ends at cable 1's mean unstretched separation (160 m), so it has
    # zero length there; turned round, the separation is (50 - 100 + 10 - 160) / 2 = -100 m.
    d = np.zeros(D.design_size(2))
    d[D.D_OMEGA], d[D.D_M1], d[D.D_M2] = 0.1, 1e3, 1e3
    d[D.D_I1:D.D_I1 + 9] = d[D.D_I2:D.D_I2 + 9] = np.diag([1.0, 2.0, 2.5]).ravel()
    for i, (bx, l0) in enumerate(((-100.0, 50.0), (-160.0, 10.0))):
        o = D.D_CAB + D.DCAB * i
        d[o + D.DC_B], d[o + D.DC_AE], d[o + D.DC_L0], d[o + D.DC_SEG] = bx, 1e5, l0, 1.0
    count, texts = _same_problems(core, d, 2)
    assert texts == ["cable[2]: zero length at the unstretched configuration"]
    d[D.D_CAB + D.DC_B::D.DCAB] = [100.0, 160.0]
    count, texts = _same_problems(core, d, 2)
    assert count == 1 and texts[0].startswith("cable: the unstretched separation along body x is -100 m;")
    d[D.D_TENSION_ONLY] = 0.5
    count, texts = _same_problems(core, d[:D.D_CAB], 0)
    assert texts[-1] == "cable: at least one cable is needed"
    problems = np.zeros((3, D.PROBLEM_SIZE))
    assert core.validate(d, 2, problems) == 1 and D.problem_text(problems[0], D.field_names(2)) == (
        "tension_only: must be 0 or 1, got 0.5")


def test_more_problems_than_rows_are_counted_and_the_first_kept(core, fig3):
    d = D.design_from_case(fig3)
    d[D.D_CAB + D.DC_AE::D.DCAB] = -1.0
    d[D.D_CAB + D.DC_L0::D.DCAB] = -1.0
    problems = np.zeros((3, D.PROBLEM_SIZE))
    assert core.validate(d, 4, problems) == 8
    assert [D.problem_text(r, D.field_names(4)) for r in problems] == [
        "cable[1].AE: must be > 0, got -1", "cable[2].AE: must be > 0, got -1", "cable[3].AE: must be > 0, got -1"]


# ---------------------------------------------------------------- kernel parameters
def _library_params(case):
    m = Model(case)
    return kernel.params(m.Omega, m.m, m.tension_only, m.damped, m.I1, m.I2, m.T_ext, m.a, m.b, m.AE, m.l0, m.c,
                         m.l0dot, m.alive, m.t_ref, chain=propagator.chain_params(m))


def test_to_params_equals_kernel_params(core, fig3):
    rng = np.random.default_rng(2)
    for c in [fig3, general_case(), *designs(12)]:
        d = D.design_from_case(c)
        if rng.random() < 0.5:              # damping on some cables
            d[D.D_CAB + D.DC_C::D.DCAB] = rng.uniform(0, 1e3, c.N) * (rng.random(c.N) < 0.5)
            c = type(c)(**{**c.__dict__, "damping": d[D.D_CAB + D.DC_C::D.DCAB].copy()})
        ref = _library_params(c)
        P = np.full(len(ref), np.nan)
        assert core.to_params(d, c.N, P) == 0
        for o in (kernel.P_I1INV, kernel.P_I2INV):     # an inverse: to 1e-15 of its size
            assert_allclose(P[o:o + 9], ref[o:o + 9], rtol=0, atol=1e-15 * np.abs(ref[o:o + 9]).max())
        rest = np.r_[0:kernel.P_I1INV, kernel.P_I1INV + 9:kernel.P_I2INV, kernel.P_I2INV + 9:len(ref)]
        assert_allclose(P[rest], ref[rest], rtol=1e-15, atol=0), c.name


# ---------------------------------------------------------------- initial state, tolerances
def test_initial_state_and_tolerance_scale_equal_the_librarys(core, fig3):
    rng = np.random.default_rng(4)
    for c in [fig3, general_case(True), *designs(10)]:
        e = eqm.solve(c)
        P = np.zeros(kernel.params_size(c.N))
        core.to_params(D.design_from_case(c), c.N, P)
        for scale_dq in (0.0, 1e-3, 0.3):
            dq, dqdot = rng.normal(size=9) * scale_dq, rng.normal(size=9) * scale_dq * abs(c.Omega)
            dq[3:6] *= e.separation
            y = np.full(20, np.nan)
            core.initial_state(P, np.array(e.p), dq, dqdot, y)
            ref = coords.state_from_q(e, c.Omega, dq, dqdot)
            assert_allclose(y, ref, rtol=1e-15, atol=1e-15 * np.abs(ref[SLICES.R]).max()), c.name
            s = np.full(20, np.nan)
            core.tolerance_scale(P, np.array(e.p), ref, s)
            assert_allclose(s, propagator.tolerance_scale(c, e, ref), rtol=1e-14, atol=0), c.name


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_valid_cases_drawn_by_hypothesis_pass_the_checks(case):
    assert D.validate(D.design_from_case(case), case.N, np.zeros((4, D.PROBLEM_SIZE))) == 0


# ---------------------------------------------------------------- equilibrium
NOTE_FLAGS = (("may not be the design branch", D.EQ_FLAG_NOT_DESIGN),
              ("reached another equilibrium", D.EQ_FLAG_OTHER_FIRST),
              ("in compression at equilibrium", D.EQ_FLAG_COMPRESSED),
              ("turned by more than 90 degrees", D.EQ_FLAG_TURNED))


def params_of(case):
    P = np.zeros(kernel.params_size(case.N))
    assert D.to_params(D.design_from_case(case), case.N, P) == 0
    return P


def core_equilibrium(core, case, tol=eqm.DEFAULT_TOL, max_iter=eqm.DEFAULT_MAX_ITER):
    p, t, active, info = (np.full(k, np.nan) for k in (9, case.N, case.N, D.INFO_SIZE))
    status = core.equilibrium(params_of(case), tol, max_iter, p, t, active, info)
    return status, p, t, active, info


def floor_effect(case, e):
    """The first-order change of p and of the tensions that residuals of the size of the
    solver's rounding floor make (floor of equilibrium.tolerances: FLOOR_FACTOR eps k_i (|R| +
    |a_i| + |b_i| + L_i) per cable), |∇⁺| floor with ∇ of eq 30 at the solution, y held.

    A solve that ends on the floor (stiff cables at a tiny strain) fixes p only to these digits,
    whichever implementation runs it: two that round differently agree to them, not to 1e-12.
    Tensions k (L - l0) carry, beside, the floor itself."""
    p = np.array(e.p)
    _, floor = eqm.tolerances(case, p, e.active)
    pinv = np.linalg.pinv(eqm.jacobian(case, p, e.active)[:, eqm.FREE])
    dp = np.zeros(9)
    dp[eqm.FREE] = np.abs(pinv) @ floor
    A, B = eqm.euler123(p[0:3]), eqm.euler123(p[6:9])
    l, L = cables.geometry(case.a, case.b, A, B, p[3:6])
    dL = cables.length_partials(case.a, case.b, eqm.euler123_partials(p[0:3]), eqm.euler123_partials(p[6:9]), l, L)
    rounding = eqm.FLOOR_FACTOR * np.finfo(float).eps * case.k * (
        e.separation + np.linalg.norm(case.a, axis=1) + np.linalg.norm(case.b, axis=1) + L)
    return dp, rounding + case.k * (np.abs(dL) @ dp) * e.active


def assert_equals_solve(core, case):
    """The core's equilibrium is solve's: the same p (to 1e-12 rad and 1e-12 |R|, or the effect
    of the rounding floor where larger: :func:`floor_effect`), tensions (1e-12 relative beside
    the floor's effect), slack set, counters and notes. Returns (e, p, active, used): used says
    whether the floor's effect was needed."""
    e = eqm.solve(case)
    status, p, t, active, info = core_equilibrium(core, case)
    flags = sum(flag for words, flag in NOTE_FLAGS if any(words in note for note in e.notes))
    assert status == (D.EQ_OK_NOT_DESIGN_BRANCH if flags & D.EQ_FLAG_NOT_DESIGN else D.EQ_OK), (case.name, status)
    assert info[D.EQ_I_FLAGS] == flags, (case.name, e.notes)
    assert (info[D.EQ_I_ITERATIONS], info[D.EQ_I_STRETCH], info[D.EQ_I_STEPS]) == (
        e.iterations, e.stretch_iterations, e.continuation_steps), case.name
    assert p[eqm.Y_INDEX] == 0.0 and np.array_equal(active == 1.0, e.active)
    scale = np.r_[np.ones(3), np.full(3, e.separation), np.ones(3)] * 1e-12
    dp, dt = floor_effect(case, e)
    assert np.all(np.abs(p - e.p) <= np.maximum(scale, dp)), (case.name, p - e.p, scale, dp)
    assert np.all(np.abs(t - e.tensions) <= 1e-12 * np.abs(e.tensions) + dt), (case.name, t - e.tensions, dt)
    assert info[D.EQ_I_RESIDUAL] <= 1.0 and abs(info[D.EQ_I_RESIDUAL] - e.residual_norm) <= 1e-3
    return e, p, active, bool(np.any(np.abs(p - e.p) > scale))


def assert_rhs_vanishes(case, p, active):
    """The nonlinear model's RHS (nonlinear.Model.rhs, eqs 1-15) at the steady spin built from p:
    the bodies' I ω̇ and m R̈ are within the solver's tolerance of the balances (|f_j| <= tol
    ref_j + floor_j, equilibrium.tolerances, the library's own yardstick) and the kinematics at rest."""
    point = eqm.EquilibriumPoint(p=p, A=eqm.euler123(p[0:3]), B=eqm.euler123(p[6:9]), tensions=None)
    y = coords.state_from_q(point, case.Omega, np.zeros(9), np.zeros(9))
    dy = Model(case).rhs(0.0, y)
    ref, floor = eqm.tolerances(case, p, active == 1.0)
    bound = 2 * (eqm.DEFAULT_TOL * ref + floor)         # 2: the model sums the same forces in another order
    assert np.all(np.abs(case.body1.inertia @ dy[SLICES.omega1]) <= bound[0:3]), case.name
    assert np.all(np.abs(case.m * dy[SLICES.Rdot]) <= bound[3:6]), case.name
    assert np.all(np.abs(case.body2.inertia @ dy[SLICES.omega2]) <= bound[6:9]), case.name
    assert np.abs(dy[SLICES.R]).max() == 0.0
    assert np.abs(np.r_[dy[SLICES.quat1], dy[SLICES.quat2]]).max() <= 1e-14 * abs(case.Omega)


def test_fig3_equilibrium_is_solves_and_the_rhs_vanishes(core, fig3):
    e, p, active, used = assert_equals_solve(core, fig3)
    assert not used
    assert_rhs_vanishes(fig3, p, active)


@pytest.mark.parametrize("tension_only", [False, True])
def test_a_general_case_is_solves_and_the_rhs_vanishes(core, tension_only):
    case = general_case(tension_only)
    e, p, active, used = assert_equals_solve(core, case)
    assert not used
    assert np.abs(p[eqm.ANGLES]).max() > 1e-3            # the bodies really tilt
    assert_rhs_vanishes(case, p, active)


def test_bundled_cases_are_solves():
    from cablestation.caseio import bundled_cases, load_case

    for name in bundled_cases():
        case = load_case(name)
        assert_equals_solve(D, case)


@pytest.mark.parametrize("which, size", [("python", 12), ("numba", 60)])
def test_generated_designs_are_solves_and_the_rhs_vanishes(which, size, request):
    core = D if which == "python" else request.getfixturevalue("jit")
    seen, floor_limited = set(), 0
    for case in designs(size, seed=7):
        e, p, active, used = assert_equals_solve(core, case)
        assert_rhs_vanishes(case, p, active)
        seen.add((case.tension_only, e.continuation_steps > 0, bool(e.slack)))
        floor_limited += used
    assert len(seen) >= 3, seen                             # direct and continued, slack or not
    assert floor_limited <= size // 20                      # 1e-12 holds but for a few designs on the floor


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_random_cases_drawn_by_hypothesis_are_solves(case):
    assert_equals_solve(D, case)


def test_beyond_the_centrifugal_limit_there_is_no_equilibrium(core):
    for case in corpus(6, seed=3, beyond=True):
        status, p, t, active, info = core_equilibrium(core, case)
        assert status == D.EQ_NO_EQUILIBRIUM
        with pytest.raises(eqm.NoEquilibriumError) as err:
            eqm.solve(case)
        assert info[0] == pytest.approx(eqm.centrifugal_limit(case), rel=1e-15) and info[1] == abs(case.Omega)
        mine, theirs = D.eq_text(status, info), str(err.value).split(": ", 1)[1]     # without the case's name
        assert NUMBER.sub("#", mine) == NUMBER.sub("#", theirs)
        assert_allclose([float(x) for x in NUMBER.findall(mine)], [float(x) for x in NUMBER.findall(theirs)],
                        rtol=1e-5)                                                 # solve prints 6 digits


def test_a_solve_that_cannot_converge_reports_where_it_stopped(core):
    # max_iter = 1 (one Newton step per run): solve gives up on most designs and the core must
    # too, naming the best residual and the spin rate where continuation stopped; where solve
    # still succeeds, the core finds the same point.
    failed = 0
    for case in [general_case(), *designs(6)]:
        status, p, t, active, info = core_equilibrium(core, case, max_iter=1)
        try:
            e = eqm.solve(case, max_iter=1)
        except eqm.ConvergenceError as err:
            failed += 1
            assert status == D.EQ_NOT_CONVERGED, case.name
            assert eqm.DEFAULT_TOL < info[0] < np.inf           # max_j |f_j| / ref_j: tol would be converged
            strain_spin = np.sqrt(D.CONTINUATION_STRAIN * case.k.sum() / case.m)
            assert info[1] * np.sign(case.Omega) > 0 and abs(case.Omega) * (1 - 1e-12) <= abs(info[1]) <= max(
                abs(case.Omega), strain_spin) * (1 + 1e-12)
            assert info[2] == eqm.DEFAULT_TOL
            text = D.eq_text(status, info)
            assert text.split(" (best")[0] == str(err).split(": ", 1)[1].split(" (best")[0]
            assert "try a larger max_iter, a looser tol" in text
        else:
            assert status == D.EQ_OK and np.array_equal(active == 1.0, e.active), case.name
            assert_allclose(p, e.p, rtol=0, atol=1e-12 * e.separation)
    assert failed >= 5


@pytest.mark.parametrize("tol, max_iter, status, words", [
    (0.0, 50, D.EQ_BAD_TOL, "tol: must be a number in (0, 1e-3], got 0"),
    (1e-2, 50, D.EQ_BAD_TOL, "tol: must be a number in (0, 1e-3], got 0.01"),
    (np.nan, 50, D.EQ_BAD_TOL, "tol: must be a number in (0, 1e-3], got nan"),
    (1e-10, 0, D.EQ_BAD_MAX_ITER, "max_iter: must be an integer >= 1, got 0")])
def test_bad_solver_settings_are_named(core, fig3, tol, max_iter, status, words):
    got, p, t, active, info = core_equilibrium(core, fig3, tol, max_iter)
    assert got == status and D.eq_text(got, info) == words
    with pytest.raises(eqm.InputError, match=re.escape(words.split(", got")[0])):
        eqm.solve(fig3, tol=tol, max_iter=max_iter)


def test_plain_python_and_compiled_give_the_same_bits(jit, fig3):
    for case in [fig3, general_case(), general_case(True), *designs(10, seed=5)]:
        python, compiled = core_equilibrium(D, case), core_equilibrium(jit, case)
        assert python[0] == compiled[0], case.name
        for a, b in zip(python[1:], compiled[1:], strict=True):
            assert np.array_equal(a, b), case.name
        P = params_of(case)
        y, z = np.zeros(20), np.zeros(20)
        dq = np.linspace(-0.1, 0.1, 9)
        D.initial_state(P, python[1], dq, dq, y)
        jit.initial_state(P, python[1], dq, dq, z)
        assert np.array_equal(y, z)
        s1, s2 = np.zeros(20), np.zeros(20)
        D.tolerance_scale(P, python[1], y, s1)
        jit.tolerance_scale(P, python[1], y, s2)
        assert np.array_equal(s1, s2)
