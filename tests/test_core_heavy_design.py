"""core/design.py with heavy cables (issue 21, docs/cables.md): the design vector's cable mass and
segments and their checks, the lumped bodies and chain block of to_params, heavy_equilibrium,
and the initial state and tolerances with nodes, in plain Python and compiled by numba, against
the library's statements of the same ideas (case.validate, kernel.params with chain=,
equilibrium.solve / _solve_heavy, coords.state_from_q, propagator.tolerance_scale) and against
the nonlinear RHS (kernel.rhs_chains) at the answer."""

import dataclasses
import re
from types import SimpleNamespace

import numpy as np
import pytest
from design_corpus import corpus
from numpy.testing import assert_allclose
from test_heavy import FIG3, heavy, heavy_corpus

from cablestation import chains, coords, propagator
from cablestation import equilibrium as eqm
from cablestation.case import MAX_SEGMENTS, validate
from cablestation.core import design as D
from cablestation.core import kernel
from cablestation.nonlinear import Model, node_slices

FIG3_1KG = heavy(FIG3, 1.0, 20, name="fig3-1kg-20")
FIG3_200KG = heavy(FIG3, 200.0, 7, name="fig3-200kg-7")
MIXED = heavy(FIG3, np.array([1.0, 40.0, 0.0, 3.0]), np.array([3, 4, 6, 2]), name="fig3-mixed")
"""fig3 with one massless cable among heavy ones (its 6 segments collapse to 1)."""
SMALL = [FIG3_200KG, MIXED]
"""Small enough for the plain-Python path's dense least squares in a unit test."""
CORPUS = heavy_corpus(8, seed=21)


@pytest.fixture(scope="module")
def jit():
    pytest.importorskip("numba", reason="the compiled core needs numba")
    from cablestation import compiled

    return compiled.core().design


# The compiled variants are slow tests: numba compiles the heavy solver in-process for a minute,
# and the default run holds the same source compiled natively through the FMU (test_fmu_heavy.py).
COMPILED = pytest.param("numba", marks=pytest.mark.slow)


@pytest.fixture(params=["python", COMPILED])
def core(request):
    return D if request.param == "python" else request.getfixturevalue("jit")


def params_of(case, core=D):
    P = np.full(kernel.params_size(case.N), np.nan)
    assert core.to_params(D.design_from_case(case), case.N, P) == 0
    return P


def library_params(case):
    """The P the library's compiled path runs (propagator.Propagator builds it so)."""
    m = Model(case)
    return kernel.params(m.Omega, m.m, m.tension_only, m.damped, m.I1, m.I2, m.T_ext, m.a, m.b, m.AE, m.l0, m.c,
                         m.l0dot, m.alive, m.t_ref, chain=propagator.chain_params(m))


# ---------------------------------------------------------------- the design vector
def test_the_design_vector_holds_the_declared_bodies_and_each_cables_mass_and_segments():
    case = MIXED
    d = D.design_from_case(case)
    names = D.field_names(case.N)
    assert len(d) == len(names) == D.design_size(case.N) == D.D_CAB + 11 * case.N and D.DCAB == 11
    assert d[D.D_M1] == case.declared.body1.mass != case.body1.mass
    assert_allclose(d[D.D_I2:D.D_I2 + 9], case.declared.body2.inertia.ravel(), rtol=0)
    cab = d[D.D_CAB:].reshape(case.N, D.DCAB)
    assert_allclose(cab[:, D.DC_A:D.DC_A + 3], case.declared.a, rtol=0)
    assert_allclose(cab[:, D.DC_B:D.DC_B + 3], case.declared.b, rtol=0)
    assert cab[:, D.DC_MASS].tolist() == [1.0, 40.0, 0.0, 3.0]
    assert cab[:, D.DC_SEG].tolist() == [3.0, 4.0, 1.0, 2.0]          # a massless cable has one segment
    o = D.D_CAB + 2 * D.DCAB
    assert names[o + D.DC_MASS] == "cable[3].mass" and names[o + D.DC_SEG] == "cable[3].segments"
    assert D.node_count(d, case.N) == 2 + 3 + 0 + 1 == chains.chains(case).n
    assert D.node_count(D.design_from_case(FIG3), 4) == 0
    assert D.MAX_SEGMENTS == MAX_SEGMENTS


# ---------------------------------------------------------------- checks
NUMBER = re.compile(r"[-+]?(?:nan|inf|(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?)", re.I)


def _masked(message):
    """A message with its numbers masked, and the numbers (the two sides print them differently)."""
    return NUMBER.sub("#", message), [float(x) for x in NUMBER.findall(message)]


def _problems(core, d, n):
    rows = np.full((20, D.PROBLEM_SIZE), np.nan)
    count = core.validate(d, n, rows)
    names = D.field_names(n)
    return [D.problem_text(r, names) for r in rows[:count]]


@pytest.mark.parametrize("cable, mass, segments", [
    (1, -2.0, 4.0), (2, 1.0, 0.0), (3, 1.0, 2.5), (0, 1.0, MAX_SEGMENTS + 1.0), (1, 1.0, -3.0)])
def test_bad_mass_or_segments_are_named_as_case_validate_names_them(core, cable, mass, segments):
    d = D.design_from_case(FIG3)
    o = D.D_CAB + D.DCAB * cable
    d[o + D.DC_MASS], d[o + D.DC_SEG] = mass, segments
    mine = _problems(core, d, 4)
    cab = d[D.D_CAB:].reshape(4, D.DCAB)
    theirs = validate(SimpleNamespace(body1=FIG3.body1, body2=FIG3.body2, Omega=FIG3.Omega, a=FIG3.a, b=FIG3.b,
                                      AE=FIG3.AE, l0=FIG3.l0, damping=FIG3.damping, cable_mass=cab[:, D.DC_MASS],
                                      segments=cab[:, D.DC_SEG], scenarios={}))
    assert len(mine) == len(theirs) == 1, (mine, theirs)
    (words, numbers), (their_words, their_numbers) = _masked(mine[0]), _masked(theirs[0])
    assert words == their_words and numbers == their_numbers


def test_non_finite_mass_and_segments_are_named_by_entry(core):
    d = D.design_from_case(FIG3)
    d[D.D_CAB + D.DC_MASS], d[D.D_CAB + D.DCAB + D.DC_SEG] = np.nan, np.inf
    assert _problems(core, d, 4) == ["cable[1].mass: must be finite, got nan",
                                     "cable[2].segments: must be finite, got inf"]


def test_segments_without_mass_are_refused_naming_the_field_and_the_reason(core):
    d = D.design_from_case(FIG3_200KG)
    assert _problems(core, d, 4) == []
    d[D.D_CAB + 3 * D.DCAB + D.DC_MASS] = 0.0            # an FMU built with 7 segments, its mass set to 0
    assert _problems(core, d, 4) == [
        "cable[4].mass: must be > 0: the FMU was built with 7 segments for this cable, whose nodes need mass "
        "(build it from a case with mass 0 for a massless cable)"]
    d[D.D_CAB + 3 * D.DCAB + D.DC_SEG] = 1.0             # one segment: massless is the paper's cable
    assert _problems(core, d, 4) == []


def test_valid_heavy_designs_pass_the_checks(core):
    for case in [FIG3_1KG, FIG3_200KG, MIXED, *CORPUS]:
        assert _problems(core, D.design_from_case(case), case.N) == [], case.name


# ---------------------------------------------------------------- the kernel's parameters
def test_to_params_lumps_the_ends_as_the_library_does(core):
    """P of to_params = the library's (kernel.params with the chain, from the case lumped by
    case.lump) to rounding: the lumping sums in another order (1e-14 of each entry), the inverse
    inertias by another elimination (1e-15 of their size); the chain block exactly."""
    for case in [FIG3_1KG, FIG3_200KG, MIXED, *CORPUS]:
        ref, P = library_params(case), params_of(case, core)
        inv = np.r_[kernel.P_I1INV:kernel.P_I1INV + 9, kernel.P_I2INV:kernel.P_I2INV + 9]
        for o in (kernel.P_I1INV, kernel.P_I2INV):
            assert_allclose(P[o:o + 9], ref[o:o + 9], rtol=0, atol=1e-15 * np.abs(ref[o:o + 9]).max())
        oc = kernel.chain_offset(ref)
        rest = np.setdiff1d(np.arange(oc), inv)
        scale = np.abs(ref[rest]) + 1e-14 * np.r_[np.abs(ref[kernel.P_CAB:oc]).max()]    # the attachments' size
        assert np.all(np.abs(P[rest] - ref[rest]) <= 1e-14 * scale), case.name
        assert np.array_equal(P[oc + kernel.CH_NODES:], ref[oc + kernel.CH_NODES:]), case.name
        assert_allclose(P[oc:oc + 2], ref[oc:oc + 2], rtol=1e-15), case.name


def test_to_params_of_massless_designs_is_the_librarys_bit_for_bit_but_the_inverses(core):
    for case in [FIG3, heavy(FIG3, 0.0, 20), *corpus(8, seed=7)]:
        ref, P = library_params(case), params_of(case, core)
        inv = np.r_[kernel.P_I1INV:kernel.P_I1INV + 9, kernel.P_I2INV:kernel.P_I2INV + 9]
        rest = np.setdiff1d(np.arange(len(ref)), inv)
        assert np.array_equal(P[rest], ref[rest]), case.name


# ---------------------------------------------------------------- residual and Jacobian
def _arrays(P):
    N, n, S, nz = D.heavy_sizes(P)
    return (np.empty((3, 3)), np.empty((3, 3)), np.empty((2 * N + n, 3)), np.empty((S, 3)), np.empty(S),
            np.empty((2 * N + n, 3)))


@pytest.mark.parametrize("case", [FIG3_200KG, MIXED, *CORPUS[:3]], ids=lambda c: c.name)
@pytest.mark.parametrize("lam", [1.0, 0.3])
def test_the_residual_tolerances_and_jacobians_are_the_librarys(case, lam):
    """heavy_residual, heavy_tolerances and both Jacobians (eliminated, mixed) at a point off the
    equilibrium against equilibrium.heavy_residual / heavy_laws / heavy_tolerances and the library's
    analytic heavy_jacobian / heavy_mixed_jacobian, which tests/test_heavy.py holds to complex-step
    derivatives to 1e-11; here to 1e-13 of the largest entry (the sums' order differs), with the
    nodes' mass scaled by lam (the continuation in mass)."""
    ch = chains.chains(case)._replace(mu=chains.chains(case).mu * lam)
    e = eqm.solve(case)
    P = params_of(case)
    N, n, S, nz = D.heavy_sizes(P)
    assert (n, S) == (ch.n, ch.S)
    rng = np.random.default_rng(11)
    z = np.r_[e.p, np.ravel(e.nodes)] + 1e-3 * e.separation * rng.standard_normal(nz)
    t = e.segment_tensions * (1 + 0.01 * rng.standard_normal(S))
    A, B, pts, l, L, frc = _arrays(P)
    g, tw = np.empty(nz + S), np.empty(S)
    D.heavy_residual(P, z, tw, False, lam, g, A, B, pts, l, L, frc)
    f = eqm.heavy_residual(case, ch, z)
    assert np.abs(g[:nz] - f).max() <= 1e-13 * np.abs(f).max()
    ref, floor = np.empty(nz), np.empty(nz)
    D.heavy_tolerances(P, z, lam, tw, pts, L, ref, floor)
    ref_l, floor_l = eqm.heavy_tolerances(case, ch, z)
    assert_allclose(ref, ref_l, rtol=1e-13)
    assert_allclose(floor, floor_l, rtol=1e-13)
    J, W = np.empty((nz, nz)), np.empty((8, 3, 3))
    D.heavy_jacobian(P, z, tw, False, lam, J, A, B, pts, l, L, W)
    Jl = eqm.heavy_jacobian(case, ch, z)
    assert np.abs(J - Jl).max() <= 1e-13 * np.abs(Jl).max()
    D.heavy_residual(P, z, t, True, lam, g, A, B, pts, l, L, frc)
    fm = np.r_[eqm.heavy_residual(case, ch, z, t), eqm.heavy_laws(case, ch, z, t)]
    assert np.abs(g - fm).max() <= 1e-13 * np.abs(fm).max()
    Jm = np.empty((nz + S, nz + S))
    D.heavy_jacobian(P, z, t, True, lam, Jm, A, B, pts, l, L, W)
    Jml = eqm.heavy_mixed_jacobian(case, ch, z, t)
    assert np.abs(Jm - Jml).max() <= 1e-13 * np.abs(Jml).max()


def test_the_start_is_the_librarys():
    for case in [FIG3_200KG, MIXED, *CORPUS[:3]]:
        e0 = eqm.solve(eqm._massless(case))
        P = params_of(case)
        z = np.full(D.heavy_sizes(P)[3], np.nan)
        D.heavy_start(P, np.array(e0.p), z)
        ref = eqm.heavy_start(case, chains.chains(case), e0)
        assert np.abs(z - ref).max() <= 1e-14 * e0.separation, case.name


# ---------------------------------------------------------------- the equilibrium
def core_heavy(core, case, tol=eqm.DEFAULT_TOL, max_iter=eqm.DEFAULT_MAX_ITER):
    """The instance's sequence: equilibrium (massless, lumped bodies), then heavy_equilibrium."""
    P = params_of(case)
    N, n, S, nz = D.heavy_sizes(P)
    p, tensions, active, info = np.zeros(9), np.zeros(N), np.zeros(N), np.zeros(D.INFO_SIZE)
    first = core.equilibrium(P, tol, max_iter, p, tensions, active, info)
    X, ts = np.full(3 * n, np.nan), np.full(S, np.nan)
    work = np.full(D.heavy_work_size(N, n), np.nan)
    status = core.heavy_equilibrium(P, tol, max_iter, p, X, ts, info, work)
    return first, status, p, X, ts, info, P


def assert_equals_solve(core, case, same_iterations=True):
    """The core's heavy equilibrium is solve's: p to 1e-9 rad and 1e-9 |R| (seen: 1e-16 on fig3),
    the nodes to 1e-9 |R|, the segment tensions to 1e-9 of the largest beside each segment's
    rounding floor FLOOR_FACTOR eps k_s (L_s + |from-point|) (equilibrium.heavy_tolerances: a
    stiff segment's k_s (L_s - l0_s) is no finer; seen at 0.3 of it), the same continuation steps
    and Newton iterations (unless not ``same_iterations``: then returned whether they are), a
    residual within tol."""
    e = eqm.solve(case)
    first, status, p, X, ts, info, P = core_heavy(core, case)
    assert first == D.EQ_OK and status == D.EQ_OK, (case.name, first, status, info)
    sep = e.separation
    assert np.all(np.abs(p - e.p) <= np.r_[np.ones(3), np.full(3, sep), np.ones(3)] * 1e-9), case.name
    assert np.abs(X - np.ravel(e.nodes)).max() <= 1e-9 * sep, case.name
    ch = chains.chains(case)
    pts = chains.points(ch, case.a, case.b, e.A, e.B, e.R, np.asarray(e.nodes))
    l = pts[ch.to] - pts[ch.frm]
    k = case.AE[ch.cable] / (case.l0[ch.cable] / ch.M[ch.cable])
    rounding = eqm.FLOOR_FACTOR * eqm.EPS * k * (np.linalg.norm(l, axis=1) + np.linalg.norm(pts[ch.frm], axis=1))
    assert np.all(np.abs(ts - e.segment_tensions) <= 1e-9 * np.abs(e.segment_tensions).max() + rounding), case.name
    assert info[D.EQ_I_STEPS] == e.continuation_steps, case.name
    same = info[D.EQ_I_ITERATIONS] == e.iterations
    assert same or not same_iterations, (case.name, info[D.EQ_I_ITERATIONS], e.iterations)
    assert info[D.EQ_I_RESIDUAL] <= 1.0 and abs(info[D.EQ_I_RESIDUAL] - e.residual_norm) <= 1e-3
    assert bool(int(info[D.EQ_I_FLAGS]) & D.EQ_FLAG_COMPRESSED) == bool(np.any(e.segment_tensions < 0))
    return e, p, X, ts, P, same


def assert_rhs_vanishes(case, p, X, P):
    """kernel.rhs_chains (the compiled path's heavy RHS) at the core's initial state with zero
    deviation: every body and node force balance within 4 of the solver's tolerances (as
    tests/test_heavy.check_rest_state holds the library's), the kinematics at rest."""
    ch = chains.chains(case)
    n = ch.n
    y = np.full(20 + 6 * n, np.nan)
    D.initial_state(P, p, np.zeros(9), np.zeros(9), y, X)
    dy = kernel.rhs_chains(0.0, y, P)
    Xs, V = node_slices(n)
    balance = np.r_[case.body1.inertia @ dy[4:7], case.m * dy[10:13], case.body2.inertia @ dy[17:20],
                    np.repeat(ch.mu, 3) * dy[V]]
    ref, floor = eqm.heavy_tolerances(case, ch, np.r_[p, X])
    assert np.max(np.abs(balance) / (eqm.DEFAULT_TOL * ref + floor)) <= 4.0, case.name
    assert np.abs(dy[Xs]).max() == 0.0 and np.abs(dy[7:10]).max() == 0.0


@pytest.mark.parametrize("case", SMALL, ids=lambda c: c.name)
def test_small_heavy_designs_are_solves_and_the_rhs_vanishes_plain_python(case):
    e, p, X, ts, P, _ = assert_equals_solve(D, case)
    assert_rhs_vanishes(case, p, X, P)


@pytest.mark.parametrize("case", [FIG3_1KG, FIG3_200KG, heavy(FIG3, 200.0, 20, name="fig3-200kg-20"), *CORPUS],
                         ids=lambda c: c.name)
@pytest.mark.slow
def test_heavy_designs_are_solves_and_the_rhs_vanishes_compiled(jit, case):
    e, p, X, ts, P, _ = assert_equals_solve(jit, case)
    assert_rhs_vanishes(case, p, X, P)


@pytest.mark.slow
def test_a_large_heavy_corpus_is_solves_compiled(jit):
    """tests/test_heavy.py's 120-design corpus. The answers agree on every design; the Newton
    iterations on all but a few: a long continuation (seen: 178 iterations in 9 steps of mass)
    takes least-squares steps whose rounding differs (LAPACK's against the core's Householder QR),
    and its path with them (seen on 1 of 120, the core in 145)."""
    differ = []
    for case in heavy_corpus(120, seed=99):
        e, p, X, ts, P, same = assert_equals_solve(jit, case, same_iterations=False)
        assert_rhs_vanishes(case, p, X, P)
        if not same:
            differ.append(case.name)
    assert len(differ) <= 3, differ


@pytest.mark.slow
def test_plain_python_and_compiled_give_the_same_bits(jit):
    for case in [MIXED, FIG3_200KG, CORPUS[0]]:
        python, compiled = core_heavy(D, case), core_heavy(jit, case)
        assert python[:2] == compiled[:2], case.name
        for a, b in zip(python[2:], compiled[2:], strict=True):
            assert np.array_equal(a, b), case.name


def test_without_nodes_it_returns_at_once(core):
    for case in [FIG3, heavy(FIG3, 5.0, 1)]:              # mass in one segment: lumped, no node
        P = params_of(case)
        p = np.linspace(0.1, 0.9, 9)
        info = np.arange(D.INFO_SIZE, dtype=float)
        assert core.heavy_equilibrium(P, 1e-10, 50, p, np.zeros(0), np.zeros(4), info, np.zeros(0)) == D.EQ_OK
        assert np.array_equal(p, np.linspace(0.1, 0.9, 9)) and np.array_equal(info, np.arange(D.INFO_SIZE))


def _slack_design():
    for case in corpus(60, seed=7):
        try:
            e = eqm.solve(case)
        except Exception:                 # the corpus has designs without an equilibrium; not this test's
            continue
        if e.slack:
            return dataclasses.replace(case, cable_mass=np.full(case.N, 1e-3 * case.m),
                                       segments=np.full(case.N, 3), declared=None), e.slack
    raise AssertionError("the corpus has no design with a slack cable")


def test_a_cable_slack_at_the_massless_equilibrium_is_refused_as_solve_refuses_it(core):
    """_solve_heavy refuses a heavy case whose massless equilibrium has a slack cable; the core
    names the first of them (the library's slack set of the massless, lumped case)."""
    case, _ = _slack_design()
    first, status, p, X, ts, info, P = core_heavy(core, case)
    slack = eqm.solve(eqm._massless(case)).slack
    assert first in (D.EQ_OK, D.EQ_OK_NOT_DESIGN_BRANCH) and status == D.EQ_HEAVY_SLACK
    assert info[0] == slack[0] + 1
    assert D.eq_text(status, info).startswith(f"cable {slack[0] + 1} is slack at the massless equilibrium")


def test_the_library_refuses_a_slack_heavy_case_with_its_own_error():
    case, slack = _slack_design()
    with pytest.raises(eqm.NoEquilibriumError, match="slack at the massless equilibrium") as info:
        eqm.solve(case)
    assert info.value.limit is None and info.value.Omega is None


def test_a_heavy_solve_that_cannot_converge_says_so_where_the_library_gives_up(core):
    """max_iter of 1 or 2 in the heavy stage (the massless one at the default): where the library's
    _solve_heavy raises ConvergenceError the core returns EQ_NOT_CONVERGED with the best scaled
    residual above tol; where it succeeds the core finds the same point. (fig3 200 kg x 7 at
    max_iter 1 succeeds after a long continuation in mass: 40 s in the library, left out.)"""
    failed = 0
    for case, max_iter in [(MIXED, 1), (CORPUS[0], 1), (FIG3_200KG, 2), (CORPUS[4], 2), (CORPUS[7], 1)]:
        e0 = eqm.solve(eqm._massless(case))
        P = params_of(case)
        N, n, S, nz = D.heavy_sizes(P)
        p, tensions, active, info = np.zeros(9), np.zeros(N), np.zeros(N), np.zeros(D.INFO_SIZE)
        core.equilibrium(P, eqm.DEFAULT_TOL, eqm.DEFAULT_MAX_ITER, p, tensions, active, info)
        X, ts, work = np.zeros(3 * n), np.zeros(S), np.zeros(D.heavy_work_size(N, n))
        status = core.heavy_equilibrium(P, eqm.DEFAULT_TOL, max_iter, p, X, ts, info, work)
        try:
            e = eqm._solve_heavy(case, e0, eqm.DEFAULT_TOL, max_iter)
        except eqm.ConvergenceError:
            failed += 1
            assert status == D.EQ_NOT_CONVERGED, case.name
            assert eqm.DEFAULT_TOL < info[0] < np.inf and info[1] == case.Omega and info[2] == eqm.DEFAULT_TOL
        else:
            assert status == D.EQ_OK, case.name
            assert np.abs(X - np.ravel(e.nodes)).max() <= 1e-9 * e.separation
    assert failed >= 2


def test_the_work_array_holds_the_dense_jacobian_and_its_scaled_copy():
    N, n = 4, 76                                          # fig3 x 20: 237 + 80 unknowns
    size = 9 + 3 * n + N + n
    assert size == 317 and D.heavy_work_size(N, n) >= size * size + size * (size - 1)
    size, o_J, o_Js, o_vec, o_pts, o_seg = D.heavy_layout(N, n)
    assert o_Js - o_J == size * size and o_vec - o_Js == size * (size - 1)
    assert o_seg + 6 * (N + n) == D.heavy_work_size(N, n)


# ---------------------------------------------------------------- initial state, tolerances
def test_initial_state_and_tolerance_scale_with_nodes_equal_the_librarys(core):
    rng = np.random.default_rng(8)
    for case in [FIG3_200KG, MIXED, *CORPUS[:4]]:
        e = eqm.solve(case)
        P = params_of(case)
        n = len(e.nodes)
        X = np.ravel(e.nodes).copy()
        for size in (0.0, 1e-3, 0.3):
            dq, dqdot = rng.normal(size=9) * size, rng.normal(size=9) * size * abs(case.Omega)
            dq[3:6] *= e.separation
            y = np.full(20 + 6 * n, np.nan)
            core.initial_state(P, np.array(e.p), dq, dqdot, y, X)
            ref = coords.state_from_q(e, case.Omega, dq, dqdot)
            assert_allclose(y, ref, rtol=1e-15, atol=1e-15 * e.separation), case.name
            y0 = ref.copy()                               # nodes kicked too, as a host may set them
            y0[20:] += rng.normal(size=6 * n) * size * e.separation
            s = np.full(20 + 6 * n, np.nan)
            core.tolerance_scale(P, np.array(e.p), y0, s, X)
            assert_allclose(s, propagator.tolerance_scale(case, e, y0), rtol=1e-13, atol=0), case.name


def test_massless_initial_state_is_unchanged_by_an_empty_x(core):
    e = eqm.solve(FIG3)
    P = params_of(FIG3)
    dq = np.linspace(-0.1, 0.1, 9)
    y, z = np.zeros(20), np.zeros(20)
    core.initial_state(P, np.array(e.p), dq, dq, y)
    core.initial_state(P, np.array(e.p), dq, dq, z, np.zeros(0))
    s1, s2 = np.zeros(20), np.zeros(20)
    core.tolerance_scale(P, np.array(e.p), y, s1)
    core.tolerance_scale(P, np.array(e.p), y, s2, np.zeros(0))
    assert np.array_equal(y, z) and np.array_equal(s1, s2)
