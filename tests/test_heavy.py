"""Cables with mass (issue 21, docs/cables.md): the lumping, the equilibrium with the nodes as
unknowns, the linear model with nodes and its string modes, each checked independently."""

import dataclasses

import numpy as np
import pytest
from design_corpus import corpus
from scipy.integrate import solve_ivp

from cablestation import chains, coords, linear
from cablestation import equilibrium as eqm
from cablestation.case import Body
from cablestation.caseio import load_case
from cablestation.nonlinear import Model, node_slices

FIG3 = load_case("fig3")


def heavy(case, mass, segments, **changes):
    """``case`` with every cable of ``mass`` [kg] in ``segments`` (arrays allowed), lumped anew."""
    return dataclasses.replace(case, cable_mass=np.broadcast_to(np.asarray(mass, float), (case.N,)).copy(),
                               segments=np.broadcast_to(np.asarray(segments), (case.N,)).copy(), declared=None,
                               **changes)


def heavy_corpus(size, seed):
    """Generated designs (tests/design_corpus.py) whose massless equilibrium has every cable
    taut, each given cables of 1e-5 to 0.1 of the lighter body's mass in 2-8 segments, one cable
    in four left massless."""
    rng = np.random.default_rng(seed)
    out = []
    for case in corpus(4 * size, seed=seed):
        try:
            if eqm.solve(case).slack:
                continue
        except Exception:                 # the corpus has designs without an equilibrium; not these tests'
            continue
        mass = min(case.body1.mass, case.body2.mass) * 10 ** rng.uniform(-5, -1, case.N) / case.N
        mass[rng.uniform(size=case.N) < 0.25] = 0.0
        if not mass.any():                # every design has a heavy cable
            mass[0] = min(case.body1.mass, case.body2.mass) * 1e-3 / case.N
        out.append(heavy(case, mass, rng.integers(2, 9, case.N), name=f"{case.name}-heavy"))
        if len(out) == size:
            break
    return out


CORPUS = heavy_corpus(8, seed=21)


def z_of(e):
    return np.concatenate([np.asarray(e.p), np.ravel(e.nodes)])


# ---------------------------------------------------------------- the lumping
def test_lumping_keeps_the_total_mass_the_centre_and_the_inertia_about_it():
    """The end halves added as point masses: the lumped body's mass, first and second moments
    about the declared centre equal the declared body plus the point masses (computed here
    directly, not by case.lump)."""
    case = heavy(FIG3, np.array([10.0, 20.0, 30.0, 40.0]), np.array([2, 4, 5, 8]))
    d = case.declared
    end = case.cable_mass / (2 * case.segments)
    assert case.body1.mass == pytest.approx(d.body1.mass + end.sum(), rel=1e-15)
    np.testing.assert_allclose(case.body1.mass * d.c1, end @ d.a, rtol=1e-14)     # first moment
    np.testing.assert_allclose(case.a, d.a - d.c1, rtol=0, atol=1e-14)

    def about_old_centre(I, mass, c):   # parallel axis back to the declared centre
        return I + mass * (c @ c * np.eye(3) - np.outer(c, c))

    direct = d.body2.inertia + sum(m * (r @ r * np.eye(3) - np.outer(r, r)) for m, r in zip(end, d.b, strict=True))
    np.testing.assert_allclose(about_old_centre(case.body2.inertia, case.body2.mass, d.c2), direct, rtol=1e-13)


def test_massless_cables_are_the_papers_model_bit_for_bit():
    """mass = 0 (any segments) is today's case: the same equilibrium and M, C, K arrays."""
    same = heavy(FIG3, 0.0, 20)
    assert not same.heavy and same.declared is None and chains.chains(same) is None
    e0, e1 = eqm.solve(FIG3), eqm.solve(same)
    assert np.array_equal(e0.p, e1.p) and e1.nodes is None
    l0, l1 = linear.linearize(FIG3, e0), linear.linearize(same, e1)
    for name in ("M", "C", "K", "B_l"):
        assert np.array_equal(getattr(l0, name), getattr(l1, name)), name


def test_a_chain_from_a_node_free_case_reproduces_the_papers_linear_model():
    """The chains' generic maps (chains.stiffness_partials) on cables of one segment each are a
    second derivation of eqs 81-86: K and C of fig3 with damping, to 1e-12 of the largest."""
    case = dataclasses.replace(FIG3, damping=np.array([30.0, 50.0, 70.0, 90.0]))
    e = eqm.solve(case)
    lm = linear.linearize(case, e)
    ch = chains.Chains(M=np.ones(4, int), n=0, mu=np.zeros(0), node_cable=np.zeros(0, int), cable=np.arange(4),
                       first=np.ones(4, bool), frm=np.arange(4), to=4 + np.arange(4), m1=case.body1.mass,
                       m2=case.body2.mass)
    P = chains.points(ch, case.a, case.b, e.A, e.B, e.R, np.zeros((0, 3)))
    l = P[ch.to] - P[ch.frm]
    L = np.linalg.norm(l, axis=1)
    u = l / L[:, None]
    K, C = chains.stiffness_partials(ch, case.a, case.b, e.A, e.B, P, u * e.tensions[:, None],
                                     chains.axial_stiffness(case.AE, case.l0, l, L, e.active),
                                     case.damping[:, None, None] * u[:, :, None] * u[:, None, :])
    assert np.abs(K - lm.K_c).max() <= 1e-12 * np.abs(lm.K_c).max()
    C_cables = lm.C - linear.linearize(dataclasses.replace(case, damping=np.zeros(4)), e).C
    assert np.abs(C - C_cables).max() <= 1e-12 * np.abs(C_cables).max()


# ---------------------------------------------------------------- the equilibrium
@pytest.mark.parametrize("case", [heavy(FIG3, 1.0, 20), heavy(FIG3, 200.0, 7)] + CORPUS[:4],
                         ids=lambda c: c.name if c.name != "fig3" else f"fig3-{c.cable_mass[0]:g}kg")
def test_the_analytic_jacobian_matches_complex_step(case):
    """heavy_jacobian against complex-step derivatives of heavy_residual, at the equilibrium and
    at a point off it (every column, to 1e-11 of the largest entry)."""
    ch = chains.chains(case)
    e = eqm.solve(case)
    rng = np.random.default_rng(3)
    for z in (z_of(e), z_of(e) + 1e-3 * e.separation * rng.standard_normal(len(z_of(e)))):
        J = eqm.heavy_jacobian(case, ch, z)
        Jc = np.empty_like(J)
        for k in range(len(z)):
            zc = z.astype(complex)
            zc[k] += 1e-30j
            Jc[:, k] = eqm.heavy_residual(case, ch, zc).imag / 1e-30
        assert np.abs(J - Jc).max() <= 1e-11 * np.abs(Jc).max()


def test_the_mixed_forms_jacobian_matches_complex_step():
    """heavy_mixed_jacobian (the Newton of the mixed form: segment tensions as unknowns) against
    complex-step derivatives of (heavy_residual(z, t), heavy_laws(z, t)), off the equilibrium,
    on fig3 and a generated design: to 1e-11 of the largest entry."""
    rng = np.random.default_rng(5)
    for case in (heavy(FIG3, 1.0, 5), CORPUS[1]):
        ch = chains.chains(case)
        e = eqm.solve(case)
        z = z_of(e) + 1e-3 * e.separation * rng.standard_normal(len(z_of(e)))
        t = e.segment_tensions * (1 + 0.01 * rng.standard_normal(ch.S))
        J = eqm.heavy_mixed_jacobian(case, ch, z, t)
        w = np.r_[z, t]
        Jc = np.empty_like(J)
        for k in range(len(w)):
            wc = w.astype(complex)
            wc[k] += 1e-30j
            zc, tc = wc[:len(z)], wc[len(z):]
            Jc[:, k] = np.r_[eqm.heavy_residual(case, ch, zc, tc), eqm.heavy_laws(case, ch, zc, tc)].imag / 1e-30
        assert np.abs(J - Jc).max() <= 1e-11 * np.abs(Jc).max()


def check_rest_state(case):
    """Model.rhs (quaternions, the points' forces summed another way) at the equilibrium: every
    body and node force balance within a few of the solver's tolerances (heavy_tolerances)."""
    e = eqm.solve(case)
    ch = chains.chains(case)
    model = Model(case)
    y = coords.state_from_q(e, case.Omega, np.zeros(9), np.zeros(9))
    dy = model.rhs(0.0, y)
    X, V = node_slices(ch.n)
    balance = np.r_[case.body1.inertia @ dy[4:7], case.m * dy[10:13], case.body2.inertia @ dy[17:20],
                    np.repeat(ch.mu, 3) * dy[V]]
    ref, floor = eqm.heavy_tolerances(case, ch, z_of(e))
    assert np.max(np.abs(balance) / (e.tol * ref + floor)) <= 4.0
    assert np.abs(dy[X]).max() == 0.0 and np.abs(dy[7:10]).max() == 0.0


@pytest.mark.parametrize("case", [heavy(FIG3, 1.0, 20), heavy(FIG3, 200.0, 20)] + CORPUS,
                         ids=lambda c: c.name if c.name != "fig3" else f"fig3-{c.cable_mass[0]:g}kg")
def test_the_nonlinear_rhs_vanishes_at_the_equilibrium(case):
    check_rest_state(case)


@pytest.mark.slow
@pytest.mark.parametrize("case", heavy_corpus(120, seed=99), ids=lambda c: c.name)
def test_a_large_heavy_corpus_solves_and_passes_the_nonlinear_check(case):
    """120 generated heavy designs (all solved when this was written; the mixed form's Newton
    solved the three whose spin strain ~1e-9 had stalled the eliminated form)."""
    check_rest_state(case)


def test_the_equilibrium_and_the_body_modes_converge_to_the_massless_ones_as_the_mass_falls():
    """p, the tensions and the bodies' eight modal frequencies approach fig3's in proportion to
    the cable mass (100, 1, 0.01 kg per cable): each error falls by 100 with the mass."""
    e0 = eqm.solve(FIG3)
    w0 = linear.linearize(FIG3, e0).modes().frequencies[:8]
    errors = []
    for mass in (1e2, 1e0, 1e-2):
        case = heavy(FIG3, mass, 10)
        e = eqm.solve(case)
        w = linear.linearize(case, e).modes().frequencies[:8]
        errors.append((np.abs(e.p - e0.p).max() / e0.separation, np.abs(e.tensions / e0.tensions - 1).max(),
                       np.abs(w / w0 - 1).max()))
    errors = np.array(errors)
    assert np.all(errors[0] > 0)
    np.testing.assert_allclose(errors[1] / errors[0], 1e-2, rtol=0.05)
    np.testing.assert_allclose(errors[2] / errors[1], 1e-2, rtol=0.05)


def continuous_radial_tension(AE, l0, rho0, Omega, xa, xb, s):
    """The tension T(s) of a continuous straight radial cable between x_a and x_b under the
    centrifugal load (s the unstretched arc length from x_a): x'' = -κ² x with κ = Ω√(ρ0/AE)
    (dT/ds = -ρ0 Ω² x, T = AE (x' - 1)), x(0) = x_a, x(l0) = x_b: x = xa cos κs + D sin κs."""
    k = Omega * np.sqrt(rho0 / AE)
    D = (xb - xa * np.cos(k * l0)) / np.sin(k * l0)
    return AE * (k * (-xa * np.sin(k * s) + D * np.cos(k * s)) - 1.0)


def radial_case():
    """One heavy radial cable on the spin plane's x axis between two bodies (attachments on x)."""
    I = np.diag([2e5, 1e6, 1.1e6])
    from cablestation.case import Case
    return Case(name="radial", body1=Body(5e4, I), body2=Body(2e4, I), a=np.array([[8.0, 0.0, 0.0]]),
                b=np.array([[-5.0, 0.0, 0.0]]), AE=np.array([2e6]), l0=np.array([300.0]), Omega=0.02,
                cable_mass=np.array([2000.0]), segments=np.array([5]))


def test_a_radial_cables_tension_profile_converges_to_the_continuous_cables():
    """The segments' tensions against the continuous cable's (continuous_radial_tension, the same
    end points): the error falls as 1/M² (M = 5, 10, 20, 40), the tension varies along the cable
    by far more than the error, and the first string frequency converges likewise."""
    errs, w1, spread = [], [], []
    for M in (5, 10, 20, 40):
        case = dataclasses.replace(radial_case(), segments=np.array([M]), declared=None)
        e = eqm.solve(case)
        ch = chains.chains(case)
        P = chains.points(ch, case.a, case.b, e.A, e.B, e.R, np.asarray(e.nodes))
        assert np.abs(P[:, 1:]).max() <= 1e-9 * np.abs(P).max()             # straight, on the x axis
        s = (np.arange(M) + 0.5) * case.l0[0] / M
        T = continuous_radial_tension(case.AE[0], case.l0[0], case.cable_mass[0] / case.l0[0], case.Omega,
                                      P[0, 0], P[1, 0], s)
        errs.append(np.abs(e.segment_tensions - T).max() / T.max())
        spread.append(np.ptp(e.segment_tensions) / T.max())
        lm = linear.linearize(case, e)
        w1.append(min(w for k, w in enumerate(lm.modes().frequencies)
                      if (sm := linear.string_mode(lm, lm.modes().shapes[:, k])) and sm.direction == "out of plane"))
    assert min(spread) > 100 * max(errs)
    for a, b in zip(errs, errs[1:], strict=False):
        assert 3.0 < a / b < 5.0                                       # second order in 1/M
    d = np.abs(np.diff(w1))
    for a, b in zip(d, d[1:], strict=False):
        assert 3.0 < a / b < 5.0


# ---------------------------------------------------------------- the linear model
@pytest.mark.parametrize("case", [heavy(FIG3, 1.0, 20, damping=np.array([10.0, 20.0, 30.0, 40.0]))] + CORPUS[:3],
                         ids=lambda c: c.name)
def test_the_linear_model_matches_central_differences_of_the_nonlinear_rhs(case):
    """K and C against -M times central differences of q'' (coords.qddot for the bodies, the
    nodes' ẍ) in q and q', nodes included, Richardson-extrapolated: to 1e-7 of the largest entry
    of each row, lengths in units of |R_e|."""
    e = eqm.solve(case)
    lm = linear.linearize(case, e)
    model = Model(case)
    d = lm.dim
    _, V = node_slices(chains.chains(case).n)

    def acc(q, qd):
        y = coords.state_from_q(e, case.Omega, q, qd)
        return np.r_[coords.qddot(model, y), model.rhs(0.0, y)[V]]

    size = np.r_[np.ones(3), np.full(3, e.separation), np.ones(3), np.full(d - 9, e.separation)]

    def central(k, h, rates):
        dq = np.zeros(d)
        dq[k] = h * size[k]
        zero = 0 * dq
        plus, minus = (acc(zero, dq), acc(zero, -dq)) if rates else (acc(dq, zero), acc(-dq, zero))
        return -(plus - minus) / (2 * dq[k])

    Kn, Cn = np.empty((d, d)), np.empty((d, d))
    for k in range(d):                       # Richardson on steps 1e-5 and 5e-6 of the natural size
        Kn[:, k] = (4 * central(k, 5e-6, False) - central(k, 1e-5, False)) / 3
        Cn[:, k] = (4 * central(k, 5e-6, True) - central(k, 1e-5, True)) / 3
    for analytic, numeric in ((lm.K, lm.M @ Kn), (lm.C, lm.M @ Cn)):
        analytic, numeric = analytic * size, numeric * size
        scale = np.abs(analytic).max(axis=1, keepdims=True) + 1e-300
        assert np.max(np.abs(analytic - numeric) / scale) <= 1e-7


def string_modes(lm):
    modes = lm.modes()
    return [(w, linear.string_mode(lm, modes.shapes[:, k])) for k, w in enumerate(modes.frequencies)]


def test_fig3_with_1kg_cables_has_string_modes_at_the_taut_strings_frequencies():
    """Issue 21's check: at least four modes (the four cables, in and out of plane) within 1 % of
    ω_j = (jπ/L)√(T/ρ), j = 1, 2, with L the cable's equilibrium length, T its tension, ρ = m/L;
    the modal table names them."""
    case = heavy(FIG3, 1.0, 20)
    e = eqm.solve(case)
    lm = linear.linearize(case, e)
    L, T = e.lengths[0], e.segment_tensions.mean()
    found = string_modes(lm)
    for j in (1, 2):
        w = j * np.pi / L * np.sqrt(T / (1.0 / L))
        near = [sm for f, sm in found if sm and sm.direction != "axial" and sm.j == j and abs(f / w - 1) < 0.01]
        assert len(near) >= 4
        assert {sm.direction for sm in near} == {"in plane", "out of plane"}
    from cablestation.studies import eigenvalue_lines
    assert any("string mode 1 out of plane" in line for line in eigenvalue_lines(lm))


@pytest.mark.parametrize("M", [8, 20])
def test_out_of_plane_string_modes_are_the_discrete_chains(M):
    """The out-of-plane modes against the discrete chain's exact frequencies
    (2M/L)√(T/ρ) sin(jπ/2M), j = 1, 2, to 1e-9, where that formula is exact: ends that do not
    move and a uniform tension (fig3 with bodies 1e6 times heavier at 1e-3 of the spin rate).
    On fig3 itself the bodies at the ends take part (a node mass of 1/M kg against bodies of
    63 t) and the centrifugal load varies the tension by 9e-6: there the same modes are within
    1e-4 (measured up to 5.2e-5), which the test also holds."""
    for big, tol in ((1e6, 1e-9), (1.0, 1e-4)):
        case = heavy(dataclasses.replace(FIG3, body1=Body(FIG3.body1.mass * big, FIG3.body1.inertia * big),
                                         body2=Body(FIG3.body2.mass * big, FIG3.body2.inertia * big),
                                         Omega=FIG3.Omega / np.sqrt(big)), 1.0, M)
        e = eqm.solve(case)
        lm = linear.linearize(case, e)
        L, T = e.lengths[0], e.segment_tensions.mean()
        out = [(w, sm) for w, sm in string_modes(lm) if sm and sm.direction == "out of plane" and sm.j <= 2]
        assert len(out) >= 8
        for w, sm in out:
            exact = 2 * M / L * np.sqrt(T * L / 1.0) * np.sin(sm.j * np.pi / (2 * M))
            assert abs(w / exact - 1) <= tol


# ---------------------------------------------------------------- invariants of the nonlinear model
@pytest.mark.parametrize("case", [heavy(FIG3, 200.0, 6),
                                  heavy(FIG3, np.array([200.0, 0.0, 50.0, 100.0]), np.array([6, 3, 4, 5]),
                                        name="fig3-mixed")], ids=lambda c: c.name)
def test_energy_and_angular_momentum_are_conserved_without_damping(case):
    """An undamped run from a kick (scipy's DOP853 on Model.rhs: the model, not the kernel):
    energy and inertial angular momentum held to 1e-10 of their size over 2 s, while the
    strain energy moves by far more."""
    e = eqm.solve(case)
    model = Model(case)
    y0 = coords.state_from_q(e, case.Omega, np.r_[0.01, 0.0, 0.0, 0.01 * e.separation, 0, 0, 0, 0.005, 0],
                             np.r_[0.0, 0.002, 0.0, 0.0, 0.01, 0, 0, 0, 0])
    sol = solve_ivp(model.rhs, (0.0, 2.0), y0, method="DOP853", rtol=1e-12, atol=1e-12 * e.separation,
                    t_eval=np.linspace(0, 2, 11))
    Y = sol.y.T
    E, H = model.energy(Y), model.angular_momentum(sol.t, Y)
    assert np.abs(E - E[0]).max() <= 1e-10 * abs(E[0])
    assert np.abs(H - H[0]).max() <= 1e-10 * np.linalg.norm(H[0])
    U = model.strain_energy(Y)
    assert np.ptp(U) > 1e4 * 1e-10 * abs(E[0])


# ---------------------------------------------------------------- conditioning (issue 21)
def test_a_taut_kick_is_well_conditioned_and_a_cut_is_checked_by_its_invariants():
    """fig3 with 200 kg cables of 10 segments, at rtol 1e-9 and 1e-11. A rate kick from the
    equilibrium keeps every segment taut: the two runs agree to 1e-12 of |R_e| (measured 8e-13 m
    over 30 s; the issue's independent model: 1e-13 m). After cable 1 is cut (scenario cut1),
    its chain hangs loose from body 2 and its slack segments make the motion chaotic (issue 21:
    an independent lumped-mass model found 0.04 m between such runs within 50 s; here 8 mm),
    so the runs are compared by what is conserved: the inertial angular momentum across the
    cut (the cut is internal), and the energy after it (the cut segment's strain energy leaves
    at the cut)."""
    from cablestation.api import Station

    st = Station(heavy(FIG3, 200.0, 10))
    e = st.equilibrium
    t = np.arange(0.0, 30.0, 0.1)
    kick = [st.simulate(t=t, q0=np.zeros(9), qdot0=np.r_[0.0, 0.002, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.001],
                        rtol=rtol) for rtol in (1e-9, 1e-11)]
    taut = kick[0].tensions.min()
    assert taut > 0 and np.all(st.simulate(t=t, q0=np.zeros(9), qdot0=np.zeros(9)).tensions > 0)
    gap = np.abs(kick[0].states[:, 7:10] - kick[1].states[:, 7:10]).max()
    assert gap <= 1e-12 * e.separation
    cut = [st.simulate("cut1", t=t, rtol=rtol) for rtol in (1e-9, 1e-11)]
    after = t > 10.0
    for r in cut:
        assert np.abs(r.H - r.H[0]).max() <= 1e-9 * np.linalg.norm(r.H[0])
        E = r.energy[after]
        assert np.abs(E - E[0]).max() <= 1e-8 * abs(E[0])
