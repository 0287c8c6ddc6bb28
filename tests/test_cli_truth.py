"""Numbers that tell the truth at the faces: units echoed, every eigenvalue listed, the linear
separation to first order, the compile message, figures in the case's units (issue 19)."""

import dataclasses
import re
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from numpy.testing import assert_allclose

from cablestation import Station, plots, report, responses, studies
from cablestation.caseio import load_case
from cablestation.cli import main

CASES = Path(__file__).parent / "cases"


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture
def heavy(tmp_path):
    """Issue 19's 6-cable design in turn and min units, with damping = 120000 N min/m per cable."""
    text = (CASES / "six.toml").read_text().replace("damping = 33.333333333333336", "damping = 120000.0")
    assert text.count("damping = 120000.0") == 6
    path = tmp_path / "heavy.toml"
    path.write_text(text)
    return path


def test_case_command_prints_every_field_in_si_beside_the_files_units(capsys, heavy):
    code, out, _ = run_cli(capsys, "case", heavy)
    assert code == 0
    # 120000 N min/m is 7.2e6 N s/m; 4 turn/min is 4 * 2 pi / 60 rad/s.
    assert out.count("damping 7.2e+06 N*s/m (120000 N*min/m)") == 6
    assert f"spin_rate     {4 * 2 * np.pi / 60:.6g} rad/s (4 turn/min)" in out
    assert "units declared: angle = turn, time = min" in out
    rate = 0.001 * 2 * np.pi / 60
    assert (f"scenario.kick.rates  phi' [{rate:.6g}, {rate:.6g}, {rate:.6g}] rad/s "
            "([0.001, 0.001, 0.001] turn/min)") in out
    assert "scenario.kick.t_end  600 s (10 min)" in out
    for field in ("body1.mass", "body2.inertia row 3", "cable[6]", "AE 3e+06 N", "l0 100 m"):
        assert field in out


def test_modes_lists_every_eigenvalue(capsys, heavy):
    code, out, _ = run_cli(capsys, "modes", heavy)
    assert code == 0
    lm = Station(load_case(heavy)).linear
    modes = lm.modes()
    assert len(modes.real_eigenvalues) >= 4
    assert f"+ {len(modes.real_eigenvalues)} real eigenvalues (overdamped motions: no oscillation)" in out
    for lam, tau in zip(modes.real_eigenvalues, modes.time_constants, strict=True):
        assert re.search(rf"{lam:16.6g}\s+{tau:17.6g}", out), lam
    for w, zeta in zip(modes.frequencies, modes.damping_ratios, strict=True):
        assert f"{w:17.6g}" in out and (f"{zeta:13.3g}" in out or abs(zeta) < studies.ROUNDING)
    assert "+ 2 zero eigenvalues, two for each rigid motion: the rigid turn of the whole system about z" in out


def test_campbell_takes_the_case_units_or_says_rad_per_s(capsys, tmp_path):
    code, out, _ = run_cli(capsys, "campbell", CASES / "six.toml", "--spin-rates", "1:4:4", "--case-units")
    assert code == 0 and "against spin rate [rad/s] (turn/min)" in out
    rows = [line.split() for line in out.splitlines() if line.startswith("  ") and "(" in line[:25]]
    assert_allclose([float(r[0]) for r in rows], np.array([1.0, 2.0, 3.0, 4.0]) * 2 * np.pi / 60, rtol=1e-4)
    code, _, err = run_cli(capsys, "campbell", CASES / "steel.toml", "--spin-rates", "1:4:4", "--case-units")
    assert code == 2 and "--case-units: steel declares no angle or time unit; give --spin-rates in rad/s" in err
    with pytest.raises(SystemExit):
        main(["campbell", "--help"])
    assert "N spin rates from A to B, in rad/s" in " ".join(capsys.readouterr().out.split())


def test_linear_separation_is_the_first_order_distance():
    # Issue 19's 2-cable design: from r1 = -2.07 m the rigid turn about z carries r2 far away
    # (~145 m in 400 s); |R_e + r| would read it as 100 m of stretch. To first order the
    # distance is |R_e| + ê·r, and r1 stays within its initial 2.07 m.
    st = Station(load_case(CASES / "offaxis.toml"))
    e = st.equilibrium
    li = st.simulate("offset", model="linear", dt=1.0)
    assert np.abs(li.q[:, 4]).max() > 50                           # the drift is there
    e_hat = np.asarray(e.R) / e.separation
    assert_allclose(li.separation, e.separation + li.q[:, 3:6] @ e_hat, rtol=1e-14)
    assert np.abs(li.separation - e.separation).max() <= 2.07 * (1 + 1e-6)
    # The two-cable design leaves the linear range at 2 m (a cable goes slack); at 2 cm the
    # nonlinear distance agrees with the first-order one to second order, drift and all.
    q0, t = np.r_[0, 0, 0, -0.0207, 0, 0, 0, 0, 0], np.linspace(0.0, 400.0, 401)
    small_li = st.simulate(model="linear", t=t, q0=q0, qdot0=np.zeros(9))
    small_nl = st.simulate(model="nonlinear", t=t, q0=q0, qdot0=np.zeros(9))
    assert np.abs(small_nl.separation - small_li.separation).max() < 0.02 * 0.0207


def test_the_first_compiled_run_says_it_compiles(capsys, monkeypatch, tmp_path):
    from cablestation import compiled
    built = []
    monkeypatch.delenv("CABLESTATION_NUMBA", raising=False)
    monkeypatch.setattr(compiled, "aot_path", lambda: tmp_path / "aot" / "module.so")
    monkeypatch.setattr(compiled, "sampler", lambda: built.append(1))
    code, _, err = run_cli(capsys, "simulate", "fig3", "--scenario", "case1", "--t-end", "0.2", "--out",
                           tmp_path / "x.csv")
    # (the propagator asks for the sampler too; the fake returns None, so it runs on numpy)
    assert code == 0 and len(built) >= 1
    assert err.startswith("compiling the fast path (once per machine, about a minute)...\n")
    # Once built (or known to fail), nothing is said.
    (tmp_path / "aot").mkdir()
    (tmp_path / "aot" / "failed").write_text("no compiler")
    code, _, err = run_cli(capsys, "simulate", "fig3", "--scenario", "case1", "--t-end", "0.2", "--out",
                           tmp_path / "x.csv")
    assert code == 0 and "compiling" not in err


def svg_text(path):
    return Path(path).read_text()


@pytest.fixture
def svg_fonts():
    old = matplotlib.rcParams["svg.fonttype"]
    matplotlib.rcParams["svg.fonttype"] = "none"        # text kept as text, to be read back
    yield
    matplotlib.rcParams["svg.fonttype"] = old


def test_figures_use_the_cases_units_and_scenario_names(tmp_path, svg_fonts):
    st = Station(load_case(CASES / "steel.toml"))
    small = dataclasses.replace(st.case.scenario("kick"), rates=1e-3 * np.asarray(st.case.scenario("kick").rates))
    c = st.compare(small, t_end=20.0, dt=0.5)
    path = plots.time_responses(tmp_path / "c.svg", c.nonlinear, c.linear, c.equilibrium, "steel kick", case=st.case)
    text = svg_text(path)
    assert " ft" not in text and "max |linear − nonlinear|: distance " in text
    footer = text                        # the footer's two lines are text elements of the SVG
    # Significant digits by magnitude: an angle error of 1e-8 rad is not "0.000 deg".
    diff = responses.compare(c.nonlinear, c.linear, c.equilibrium)
    assert max(v[0] for k, v in diff.items() if k != "distance") < 1e-6
    for k, (mx, _) in diff.items():
        if k != "distance":
            assert f"{k} {report.number(mx, 3)} rad ({report.number(np.degrees(mx), 3)} deg)" in footer
    assert f"distance {report.number(diff['distance'][0], 3)} m" in footer
    vm = studies.validity_map(st.case, "kick", t_end=20.0, dt=1.0, scales=(0.3, 1.0), fractions=(-0.1, 0.1))
    text = svg_text(plots.validity(tmp_path / "v.svg", vm, case=st.case))
    assert "Case I" not in text and "'kick'" in text and " ft" not in text
    fig3 = load_case("fig3")
    assert "ft)]" in svg_text(plots.validity(tmp_path / "v3.svg", vm, case=fig3))    # fig3 declares feet


def test_validity_shows_absolute_errors_and_the_tolerance(capsys):
    from cablestation.cli import _validity_lines
    st = Station(load_case(CASES / "steel.toml"))
    vm = studies.validity_map(st.case, "kick", t_end=20.0, dt=1.0, scales=(0.3, 1.0), fractions=(-0.1, 0.1))
    x = vm.marks_errors["kick"]
    assert x["distance_rel"] == pytest.approx(x["distance"] / x["distance_excursion"], rel=1e-12)
    line = next(s for s in _validity_lines(vm, st.case) if s.strip().startswith("kick:"))
    assert f"distance error {x['distance']:.3g} m = {100 * x['distance_rel']:.3g} % of the excursion " \
           f"{x['distance_excursion']:.3g} m" in line
    assert f"angle error {x['angle']:.3g} rad" in line
    # An excursion below rtol |R_e| is said to be so.
    tiny = dataclasses.replace(vm, marks_errors={"kick": {**x, "distance_excursion": 0.1 * vm.distance_floor}})
    assert any("below the integration tolerance" in s for s in _validity_lines(tiny, st.case))
