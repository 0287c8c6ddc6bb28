"""Heavy cables (issue 21) through the library's faces: case files, the case report, linear
responses, studies and sweep points (docs/cables.md)."""

import copy
import dataclasses
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cablestation import CaseError, InputError, Station, coords, linear, nonlinear, report, responses, studies
from cablestation import equilibrium as eqm
from cablestation.caseio import case_from_dict, load_case
from cablestation.cli import main

FIG3 = tomllib.loads(resources.files("cablestation.cases").joinpath("fig3.toml").read_text())
EXAMPLE = Path(__file__).parents[1] / "examples" / "fig3_heavy.toml"
LB = 0.45359237            # kg, exact (the international pound, 1959)
SLUG_FT2 = LB * 9.80665 / 0.3048 * 0.3048**2      # kg m², exact: 1 slug = 1 lbf s²/ft


def with_cables(**per_cable):
    """fig3's TOML data with the given keys set on cable 2 (key: value)."""
    data = copy.deepcopy(FIG3)
    data["cable"][1].update(per_cable)
    return data


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


# ---------------------------------------------------------------- case files
def test_cable_mass_is_read_in_the_files_mass_unit_exactly():
    case = case_from_dict(with_cables(mass=200.0, segments=10))
    # fig3 declares mass = "lb"; pint's factor is the exact one to the last bit or two
    assert case.cable_mass[1] == pytest.approx(200.0 * LB, rel=1e-15)
    assert case.cable_mass[[0, 2, 3]].tolist() == [0.0, 0.0, 0.0]
    assert case.segments.tolist() == [1, 10, 1, 1] and case.segments.dtype.kind == "i"
    assert case.heavy and case.declared.body1.mass == pytest.approx(140000 * LB, rel=1e-15)
    # the end halves, 200 lb / (2 * 10) = 10 lb, go into each body
    assert case.body1.mass == pytest.approx((140000 + 10) * LB, rel=1e-15)


@pytest.mark.parametrize("value, message", [
    ({"segments": 2.5}, "cable[2].segments: must be a whole number from 1 to 1000, got 2.5"),
    ({"segments": 0}, "cable[2].segments: must be a whole number from 1 to 1000, got 0"),
    ({"segments": 1001}, "cable[2].segments: must be a whole number from 1 to 1000, got 1001"),
    ({"segments": "ten"}, "cable[2].segments: expected a number, got 'ten'"),
    ({"segments": True}, "cable[2].segments: expected a number, got True"),
    ({"segments": float("inf")}, "cable[2].segments: must be finite, got inf"),
    ({"mass": -1.0}, "cable[2].mass: must be >= 0, got -1.0"),
    ({"mass": float("nan")}, "cable[2].mass: must be finite, got nan"),
    ({"mass": [1.0]}, "cable[2].mass: expected a number, got [1.0]"),
])
def test_bad_mass_or_segments_is_one_message_naming_the_field(value, message):
    with pytest.raises(CaseError) as info:
        case_from_dict(with_cables(**value), "bad.toml")
    assert info.value.problems == [message]


def test_the_cli_reports_a_bad_segments_in_one_line_without_traceback(capsys, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(EXAMPLE.read_text().replace("segments = 10", "segments = 0.5", 1))
    code, out, err = run_cli(capsys, "case", path)
    assert code == 2 and out == ""
    assert err == (f"cablestation: error: {path}: cable[1].segments: must be a whole number from 1 to 1000, "
                   "got 0.5\n")


def test_massless_cables_are_todays_model_bit_for_bit():
    """mass = 0 (with any segments) or no mass key: the same equilibrium and M, C, K, bit for bit."""
    absent = case_from_dict(copy.deepcopy(FIG3))
    zero = copy.deepcopy(FIG3)
    for table in zero["cable"]:
        table.update(mass=0.0, segments=20)
    zero = case_from_dict(zero)
    assert not zero.heavy and zero.declared is None
    e0, e1 = eqm.solve(absent), eqm.solve(zero)
    assert e1.nodes is None
    for name in ("p", "A", "B", "tensions", "lengths"):
        assert np.array_equal(getattr(e0, name), getattr(e1, name)), name
    l0, l1 = linear.linearize(absent, e0), linear.linearize(zero, e1)
    for name in ("M", "C", "K", "B_u", "B_l"):
        assert np.array_equal(getattr(l0, name), getattr(l1, name)), name
    assert l1.dim == 9


# ---------------------------------------------------------------- the case report
def test_the_report_shows_the_declared_and_the_lumped_bodies(capsys):
    code, out, _ = run_cli(capsys, "case", EXAMPLE)
    assert code == 0
    declared, lumped = out.split("lumped bodies")
    # declared: the file's numbers
    assert f"body1.mass    {140000 * LB:.6g} kg (140000 lb)" in declared
    assert f"a [{35 * 0.3048:.6g}, 3.048, 3.048] m ([35, 10, 10] ft)" in declared
    assert declared.count(f"mass {200 * LB:.6g} kg (200 lb); segments 10 (9 nodes of {20 * LB:.6g} kg (20 lb), "
                          f"{10 * LB:.6g} kg (10 lb) lumped into each body)") == 4
    # lumped, by hand: 4 cables x 10 lb at x = 35 ft (body 1) move its centre by
    # 4 * 10 * 35 / 140040 ft along x; Ixx gains 4 x 10 lb at 200 ft² from the x axis.
    c = 4 * 10 * 35 / 140040
    assert f"body1.mass    {140040 * LB:.6g} kg (140040 lb)" in lumped
    assert f"body1.centre  [{c * 0.3048:.6g}, 0, 0] m ([{c:.6g}, 0, 0] ft)" in lumped
    assert f"body2.centre  [{-c * 0.3048:.6g}, 0, 0] m ([{-c:.6g}, 0, 0] ft)" in lumped
    ixx = 4e5 + 4 * 10 * LB * 200 * 0.3048**2 / SLUG_FT2
    assert f"body1.inertia row 1  [{ixx * SLUG_FT2:.6g}, 0, 0] kg*m**2 ([{ixx:.6g}, 0, 0] slug*ft**2)" in lumped
    assert f"cable[1]  a [{(35 - c) * 0.3048:.6g}, 3.048, 3.048] m ([{35 - c:.6g}, 10, 10] ft)" in lumped


def test_a_massless_report_says_massless_and_has_no_lumped_bodies(fig3):
    lines = report.case_lines(fig3)
    assert sum("mass 0 kg (0 lb); segments 1 (massless)" in line for line in lines) == 4
    assert not any("lumped" in line for line in lines)


def test_the_equilibrium_command_gives_both_ends_and_the_deflection(capsys):
    code, out, _ = run_cli(capsys, "equilibrium", EXAMPLE)
    assert code == 0
    case = load_case(EXAMPLE)
    e = eqm.solve(case)
    d = eqm.deflections(case, e)
    assert d.min() > 0
    line = (f"cable 1 tension {report.quantity(e.tensions[0], 'force', case)} at body 1, "
            f"{report.quantity(e.tensions_b[0], 'force', case)} at body 2; largest distance of a node from the "
            f"chord {report.quantity(d[0], 'length', case)}")
    assert line in out


# ---------------------------------------------------------------- linear responses with nodes
def small_heavy(damping=0.0, segments=4, mass=20.0):
    """fig3 with 20 kg cables of 4 segments (3 nodes each, dim 9 + 36 = 45)."""
    return dataclasses.replace(load_case("fig3"), cable_mass=np.full(4, mass), segments=np.full(4, segments),
                               damping=np.full(4, damping), declared=None)


@pytest.fixture(scope="module")
def damped():
    case = small_heavy(damping=300.0)
    e = eqm.solve(case)
    return case, e, linear.linearize(case, e)


def test_linear_outputs_are_the_exact_ones_to_first_order(damped):
    """Tensions at both ends and deflections of the linear model against the exact ones of the
    same displaced state (nonlinear.Model's, at coords.state_from_q): the difference falls as
    ε² (x100 per decade), so the first-order terms are right, nodes and rates included."""
    case, e, lm = damped
    model = nonlinear.Model(case)
    rng = np.random.default_rng(1)
    dq = rng.normal(size=lm.dim) * np.r_[np.full(3, 1e-2), np.full(3, 0.3), np.full(3, 1e-2), np.full(36, 0.3)]
    dv = rng.normal(size=lm.dim) * 0.01
    errors = []
    for eps in (1e-2, 1e-3):
        q, v = eps * dq, eps * dv
        y = coords.state_from_q(e, case.Omega, q, v)
        exact = responses.nonlinear_outputs(model, e, np.zeros(1), y[None])
        first = responses.linear_outputs(lm, np.zeros(1), q[None], v[None])
        assert np.abs(exact.tensions - e.tensions).max() > 10.0 * eps     # the state does move them
        errors.append([np.abs(exact.tensions - first.tensions).max(),
                       np.abs(exact.tensions_b - first.tensions_b).max(),
                       np.abs(exact.deflection - first.deflection).max()])
    ratio = np.array(errors[0]) / np.array(errors[1])
    assert np.all((ratio > 70) & (ratio < 140)), ratio       # a first-order error would give 10


def test_a_heavy_linear_run_from_a_scenario(damped):
    case, e, lm = damped
    st = Station(case)
    q0, qdot0 = st.initial_conditions("case1")
    assert q0.shape == qdot0.shape == (lm.dim,) == (45,)
    assert not q0[9:].any() and not qdot0[9:].any()            # nodes at equilibrium, at rest
    sc = case.scenario("case1")
    assert np.array_equal(qdot0[:9], sc.rates)
    assert np.linalg.norm(e.R + q0[3:6]) == pytest.approx(sc.separation, rel=1e-14)
    r = st.simulate("case1", model="linear", t_end=20.0, dt=0.5)
    assert r.q.shape == (41, 45) and r.tensions.shape == r.tensions_b.shape == r.deflection.shape == (41, 4)
    # at t = 0: the first-order outputs of q0, qdot0
    assert np.array_equal(r.tensions[0], lm.tensions(q0, qdot0))
    assert np.array_equal(r.tensions_b[0], lm.end_tensions(q0, qdot0))
    assert np.array_equal(r.deflection[0], lm.deflections(q0))
    # the 9 body coordinates alone are the same initial condition
    r9 = st.simulate(model="linear", t=r.t, q0=q0[:9], qdot0=qdot0[:9])
    assert np.array_equal(r9.q, r.q)
    cols = r.columns()
    assert np.array_equal(cols["tension_b_3"], r.tensions_b[:, 2]) and np.array_equal(cols["deflection_4"],
                                                                                       r.deflection[:, 3])
    assert r.units()["deflection_1"] == "m" and r.units()["tension_b_1"] == "N"
    with pytest.raises(InputError, match=r"q0: wrong shape; expected \(9,\) or \(45,\) \(the 9 body coordinates, "
                                         r"then 3 per cable node\) instead of \(12,\)"):
        st.simulate(model="linear", t_end=1.0, q0=np.zeros(12))


def test_at_rest_at_equilibrium_a_heavy_linear_run_stays_there(damped):
    case, e, lm = damped
    r = responses.simulate_linear(lm, np.zeros(9), np.zeros(9), np.linspace(0, 10, 5))
    assert np.array_equal(r.tensions, np.tile(e.tensions, (5, 1)))
    assert np.array_equal(r.tensions_b, np.tile(e.tensions_b, (5, 1)))
    assert_allclose(r.deflection, np.tile(eqm.deflections(case, e), (5, 1)), rtol=1e-12)


def test_massless_outputs_have_no_heavy_columns(fig3):
    r = Station(fig3).simulate("case1", model="linear", t_end=1.0, dt=0.5)
    assert r.tensions_b is None and r.deflection is None
    assert list(r.columns())[-4:] == ["tension_1", "tension_2", "tension_3", "tension_4"]


def test_a_heavy_nonlinear_run_gives_both_ends_and_the_deflection(damped):
    """The response's end tensions and deflections are the model's of its states, and the
    deflection is the equilibrium bow plus the motion's (positive, under a metre here)."""
    case, e, _ = damped
    st = Station(case)
    r = st.simulate("case1", t_end=2.0, dt=1.0)
    model = nonlinear.Model(case)
    assert np.all(r.deflection > 0) and r.deflection.max() < 1.0
    assert_allclose(r.tensions_b, model.end_tensions(r.states), rtol=1e-12)
    assert_allclose(r.deflection, model.deflections(r.states), rtol=1e-12)
    assert "tension_b_1" in r.columns() and "deflection_1" in r.columns()


# ---------------------------------------------------------------- studies
def beaded_string(T, mu, h, M, j):
    """ω_j = 2 √(T / (μ h)) sin(jπ / (2M)) of a string of M - 1 equal beads μ spaced h with fixed
    ends under tension T (Rayleigh, The Theory of Sound, vol. 1, §120)."""
    return 2 * np.sqrt(T / (mu * h)) * np.sin(j * np.pi / (2 * M))


def test_the_mode_table_names_string_modes_at_the_beaded_strings_frequencies():
    """fig3's cables run along body x at z = ±10 ft: a lateral motion along the spin axis (out of
    plane) feels neither Coriolis nor centrifugal terms, and the 63 t bodies barely move, so
    those modes are the beaded string's with the equilibrium tension (its spread along a cable
    is 1e-4 of it): exactly so for the combinations of the four cables that put no net force or
    torque on the bodies, within 1e-3 for those that do. The axial waves likewise, with T/h
    replaced by the segment stiffness AE / (l0 / M)."""
    case = small_heavy()                 # 20 kg, 4 segments: beads of 5 kg
    e = eqm.solve(case)
    lm = linear.linearize(case, e)
    _, rows = studies.mode_table(lm)
    T, h = e.segment_tensions[:4].mean(), e.lengths[0] / 4
    k = case.AE[0] / (case.l0[0] / 4)
    for j in (1, 2, 3):
        out = [w for w, _, name in rows if name.startswith(f"string mode {j} out of plane")]
        assert len(out) == 4, [r[2] for r in rows]
        assert_allclose(out[:2], beaded_string(T, 5.0, h, 4, j), rtol=5e-5)
        assert_allclose(out, beaded_string(T, 5.0, h, 4, j), rtol=1e-3)
        wave = beaded_string(k * h, 5.0, h, 4, j)
        axial = [w for w, _, name in rows if name.startswith("axial wave") and abs(w / wave - 1) < 0.1]
        assert len(axial) == 4
        assert_allclose(axial, wave, rtol=1e-3)


def test_a_campbell_sweep_of_a_heavy_case_follows_the_string_lines():
    case = small_heavy(segments=2)       # one 10 kg node per cable: dim 21
    rates = np.array([0.06, 0.1, 0.16])
    sweep = studies.spin_sweep(case, rates)
    assert not sweep.no_equilibrium and not sweep.solver_failed
    for i, Om in enumerate(rates):
        c = dataclasses.replace(case, Omega=float(Om))
        e = eqm.solve(c)
        expected = np.sort(linear.linearize(c, e).modes().frequencies)
        assert_allclose(np.sort(sweep.frequencies[i][~np.isnan(sweep.frequencies[i])]), expected, rtol=1e-9)
        lines = [j for j, name in enumerate(sweep.names) if name.startswith("string mode 1 out of plane")]
        assert len(lines) == 4
        string = beaded_string(e.segment_tensions.mean(), 10.0, e.lengths[0] / 2, 2, 1)
        line = np.sort(sweep.frequencies[i, lines])             # as in the mode table's test
        assert_allclose(line[:2], string, rtol=5e-5)
        assert_allclose(line, string, rtol=1e-3)
    assert any(name.startswith("axial wave") for name in sweep.names)


def test_after_cut_relumps_the_declared_bodies_and_refuses_a_heavy_cut():
    case = dataclasses.replace(load_case("fig3"), cable_mass=np.array([0.0, 20.0, 20.0, 20.0]),
                               segments=np.full(4, 2), declared=None)
    with pytest.raises(CaseError) as info:
        studies.after_cut(case, [2], H=1.0)
    assert info.value.problems == ["cut: cable 2 has mass (20 kg); after the cut its chain stays on body 2, hanging "
                                   "free from its attachment, and a free chain's steady spin is not modelled "
                                   "(docs/cables.md): the nonlinear model runs the cut"]
    e = eqm.solve(case)
    H = nonlinear.Model(case).angular_momentum(0.0, coords.state_from_q(e, case.Omega, np.zeros(9), np.zeros(9)))[2]
    after = studies.after_cut(case, [1], H)
    c = after.case
    assert c.N == 3 and c.heavy and after.equilibrium.nodes.shape == (3, 3)
    # the declared bodies with the three heavy cables' end halves (20 kg / (2 x 2) each): lumped once
    assert c.declared.body1 == case.declared.body1
    assert c.body1.mass == pytest.approx(case.declared.body1.mass + 3 * 5.0, rel=1e-15)
    assert np.array_equal(c.declared.a, case.declared.a[1:])
    # the massless cable 1 carried no mass: the spin rate is the one with the same H
    assert after.Omega == pytest.approx(case.Omega, rel=0.05) and after.Omega != case.Omega


def test_a_heavy_validity_map(damped):
    """The validity map of a heavy case (nodes in both models): the linear model's angle error
    is small at a tenth of Case I's rates (measured 9.9e-4) and grows in proportion to the
    amplitude, as a first-order model's must (measured 10.1 times for 10 times the rates)."""
    case, e, lm = damped
    vm = studies.validity_map(case, "case1", t_end=20.0, dt=1.0, scales=(0.1, 1.0), fractions=(0.3,))
    assert vm.angular_error[0] < 2e-3 and 7.0 < vm.angular_error[1] / vm.angular_error[0] < 13.0
    assert set(vm.marks) == {"case1", "case2"}


# ---------------------------------------------------------------- sweeps
def heavy_sweep(tmp_path, grid):
    from cablestation import sweep
    path = tmp_path / "heavy_sweep.toml"
    path.write_text(f'case = "{EXAMPLE}"\n[units]\nmass = "lb"\n[grid]\n{grid}\n')
    return sweep.load_sweep(path)


def test_a_sweep_point_of_a_heavy_case_is_lumped_once(tmp_path):
    s = heavy_sweep(tmp_path, '"cable[*].mass" = { values = [0.0, 100.0, 200.0] }\n'
                              '"body1.mass" = { values = [140000.0, 150000.0] }')
    base = load_case(EXAMPLE)
    ids, values = s.points()
    assert s.names == ("cable[*].mass", "body1.mass")
    assert_allclose(values[:, 0], np.repeat([0.0, 100.0, 200.0], 2) * LB, rtol=1e-15)
    for v in values:
        case, _ = s.design(v)
        m, M1 = v
        assert np.array_equal(case.cable_mass, np.full(4, m)) and np.array_equal(case.segments, base.segments)
        # the swept body mass is the declared one; the cables' end halves m / (2 x 10) go in once
        lumped = M1 + 4 * m / 20
        if m == 0:
            assert case.declared is None and case.body1.mass == M1
        else:
            assert case.declared.body1.mass == M1
            assert case.body1.mass == pytest.approx(lumped, rel=1e-15)
        assert case.body2.mass == pytest.approx(base.declared.body2.mass + 4 * m / 20, rel=1e-15)
    # the base values (200 lb, 140000 lb: point 4) give back the base case, bit for bit
    case, _ = s.design(values[4])
    assert case.cable_mass[0] == base.cable_mass[0] and case.body1.mass == base.body1.mass
    for name in ("a", "b", "AE", "l0"):
        assert np.array_equal(getattr(case, name), getattr(base, name)), name
    assert np.array_equal(case.body1.inertia, base.body1.inertia)


def test_segments_are_not_swept_and_the_python_slave_fmu_refuses_cable_nodes(tmp_path):
    with pytest.raises(CaseError, match=r'grid\."cable\[2\]\.segments": a cable\'s segments set the model\'s size'):
        heavy_sweep(tmp_path, '"cable[2].segments" = { values = [4.0] }')
    from cablestation import fmu
    with pytest.raises(InputError, match="the Python-slave FMU carries no cable nodes"):
        fmu.build(load_case(EXAMPLE), tmp_path / "x.fmu", engine="python")
    assert not (tmp_path / "x.fmu").exists()


def test_a_heavy_sweep_on_a_local_cluster_gives_each_points_equilibrium_and_modes(tmp_path):
    """The library engine on a real dask LocalCluster, no scenario (the points' nonlinear runs
    need the time integration with nodes): each row equals the equilibrium and modes of the case
    file with that cable mass, solved here."""
    pytest.importorskip("dask.distributed")
    pq = pytest.importorskip("pyarrow.parquet")
    from dask.distributed import LocalCluster

    from cablestation import sweep
    s = heavy_sweep(tmp_path, '"cable[*].mass" = { values = [0.0, 400.0] }')
    out = tmp_path / "heavy.parquet"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0") as c:
        sweep.run(s, out, scheduler=c.scheduler_address, quiet=True)
    rows = pq.read_table(out).to_pylist()
    assert [r["point"] for r in rows] == [0, 1] and all(r["error"] is None for r in rows)
    for row, mass in zip(rows, ("0.0", "400.0"), strict=True):
        path = tmp_path / f"m{mass}.toml"
        path.write_text(EXAMPLE.read_text().replace("mass = 200.0", f"mass = {mass}"))
        case = load_case(path)
        assert case.heavy == (mass != "0.0")
        e = eqm.solve(case)
        w = linear.linearize(case, e).modes().frequencies
        # to rounding, not bit for bit: the worker's BLAS runs on another thread count than this
        # process's, and LAPACK's sums (lstsq in Newton, eig) change order with it (CI saw 3.6e-13
        # relative on the lowest of 234 frequencies)
        assert row["separation"] == pytest.approx(e.separation, rel=1e-13)
        assert row["tension_min"] == pytest.approx(e.tensions.min(), rel=1e-12)
        assert row["tension_max"] == pytest.approx(e.tensions.max(), rel=1e-12)
        assert abs(row["freq_min"] - w.min()) <= 1e-12 * w.max()
        assert row["freq_max"] == pytest.approx(w.max(), rel=1e-12)
    assert rows[1]["freq_max"] > 10 * rows[0]["freq_max"]      # the axial waves of the nodes


def test_the_modes_command_counts_the_nodes_eigenvalues(capsys):
    code, out, _ = run_cli(capsys, "modes", EXAMPLE)
    assert code == 0
    # 9 body coordinates + 4 cables x 9 nodes x 3 = 117 coordinates, 234 eigenvalues
    assert "Modes of fig3_heavy (linear model, eq 87): all 234 eigenvalues" in out
    assert "string mode 1 out of plane" in out and "axial wave" in out
