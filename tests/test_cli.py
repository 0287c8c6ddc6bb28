"""The command line, including the main job (`cablestation demo`)."""

import dataclasses
import json
import os
import re

import numpy as np
import pytest

from cablestation import equilibrium as eqm
from cablestation import linear, responses
from cablestation.cli import main

from conftest import FT


def run_cli(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_equilibrium_json(capsys, fig3):
    code, out, _ = run_cli(capsys, "equilibrium", "fig3", "--json")
    data = json.loads(out)
    assert code == 0
    assert set(data) >= {"phi", "R", "theta", "separation", "tensions", "iterations", "residual_norm"}
    assert data["separation"] / FT == pytest.approx(190.68, abs=0.005)      # paper, Fig. 4 text
    assert len(data["tensions"]) == fig3.N


def test_equilibrium_in_si_and_the_case_units(capsys, fig3, tmp_path):
    code, out, err = run_cli(capsys, "equilibrium", "fig3", "--verbose")
    assert code == 0
    assert "0 Newton iterations, 0 continuation steps, 1 pre-stretch iteration;" in out
    e = eqm.solve(fig3)
    assert f"|R|    {e.separation:.6g} m ({e.separation / FT:.6g} ft)" in out       # fig3 declares feet
    assert f"tension {e.tensions[0]:.6g} N ({e.tensions[0] / 4.4482216152605:.6g} lbf)" in out
    assert "stretch 1: scaled residual" in err and "newton 0: scaled residual" in err    # --verbose history
    # A case in SI declares no units: SI alone, %g-style (no 0.0000 for small numbers).
    si = tmp_path / "si.toml"
    cables = "".join(f"[[cable]]\na = [10.0, {y}, {z}]\nb = [-10.0, {y}, {z}]\nAE = 1.57e7\nl0 = 100.0\n"
                     for y, z in ((3.0, 0.0), (-1.5, 2.6), (-1.5, -2.6)))
    si.write_text("spin_rate = 0.003\n[body1]\nmass = 6e4\ninertia = [[1e6, 0, 0], [0, 2e6, 0], [0, 0, 2.5e6]]\n"
                  "[body2]\nmass = 6e4\ninertia = [[1e6, 0, 0], [0, 2e6, 0], [0, 0, 2.5e6]]\n" + cables)
    code, out, _ = run_cli(capsys, "equilibrium", str(si))
    assert code == 0 and "ft" not in out and "lbf" not in out and "0.0000" not in out


def test_solver_options_and_failures(capsys):
    code, _, err = run_cli(capsys, "equilibrium", "fig3", "--tol", "0")
    assert code == 2 and "tol: must be a number in (0, 1e-3]" in err
    code, _, err = run_cli(capsys, "campbell", "fig3", "--spin-rates", "0.1:0.2:2", "--max-iter", "0")
    assert code == 2 and "max_iter: must be an integer >= 1" in err
    code, out, _ = run_cli(capsys, "equilibrium", "fig3", "--tol", "1e-6", "--max-iter", "3", "--json")
    assert code == 0 and json.loads(out)["residual_norm"] <= 1e-6


def test_linearize_json(capsys, fig3):
    code, out, _ = run_cli(capsys, "linearize", "fig3", "--json")
    data = json.loads(out)
    lm = linear.linearize(fig3)
    assert data["q"][0] == "phi1" and np.allclose(data["K"], lm.K, rtol=1e-15)
    assert np.all(np.diff(data["frequencies"]) > 0) and len(data["frequencies"]) == 8


def test_simulate_csv(capsys, tmp_path, fig3):
    path = tmp_path / "out.csv"
    code, _, err = run_cli(capsys, "simulate", "fig3", "--scenario", "case1", "--t-end", "2", "--dt", "0.5",
                           "--out", str(path))
    assert code == 0 and "wrote 5 rows" in err
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    assert header[:3] == ["time", "separation", "phi1"] and header[-1] == f"tension_{fig3.N}"
    row = [float(v) for v in lines[1].split(",")]
    assert row[1] == pytest.approx(190.95 * FT, rel=1e-12)                    # Case I initial separation
    code, out, _ = run_cli(capsys, "simulate", "fig3", "--scenario", "case1", "--model", "linear", "--t-end", "1")
    assert code == 0 and len(out.splitlines()) == 12


def test_errors_are_one_clear_line(capsys):
    code, _, err = run_cli(capsys, "simulate", "fig3", "--scenario", "nope")
    assert code == 2 and "unknown scenario 'nope'" in err
    code, _, err = run_cli(capsys, "equilibrium", "no/such/file.toml")
    assert code == 2 and "cannot read case" in err
    code, _, err = run_cli(capsys, "campbell", "fig3", "--spin-rates", "0.1:0.2")
    assert code == 2 and "--spin-rates: expected A:B:N" in err


@pytest.fixture
def figures(monkeypatch):
    """The matplotlib figures the commands save, in order (each still saved to its file)."""
    from matplotlib.figure import Figure
    saved, save = [], Figure.savefig

    def record(self, *args, **kwargs):
        saved.append(self)
        return save(self, *args, **kwargs)
    monkeypatch.setattr(Figure, "savefig", record)
    return saved


def _same_shape(a, b):
    """a and b equal up to a positive factor (a unit), to round-off."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return a.shape == b.shape and np.allclose(a / np.abs(a).max(), b / np.abs(b).max(), rtol=1e-9, atol=1e-12)


def test_compare_reports_max_and_rms(capsys, tmp_path, figures, fig3):
    code, out, _ = run_cli(capsys, "compare", "fig3", "--scenario", "case1", "--json", "--plot",
                           str(tmp_path / "c.png"))
    data = json.loads(out)                               # stdout holds the JSON alone
    assert code == 0 and (tmp_path / "c.png").stat().st_size > 10_000
    assert set(data) == set(responses.PAPER_QUANTITIES)
    assert data["distance"]["max"] / FT < 0.05 and data["distance"]["rms"] <= data["distance"]["max"]
    # The figure: every panel against the 300 s of Case I; the tension panel draws the
    # nonlinear tensions of each cable and the linear one of cable 1, in whatever unit it labels.
    (fig,) = figures
    for ax in fig.axes:
        assert ax.get_lines() and ax.get_ylabel(), ax.get_title()
        for line in ax.get_lines():
            x = line.get_xdata()
            assert x[0] == 0.0 and x[-1] == 300.0 and len(x) == 3001, ax.get_title()
    assert any("time" in ax.get_xlabel() and "[s]" in ax.get_xlabel() for ax in fig.axes)
    tension = next(ax for ax in fig.axes if "tension" in ax.get_ylabel())
    from cablestation import Station
    c = Station(fig3).compare("case1")
    drawn = [line.get_ydata() for line in tension.get_lines()]
    for k in range(fig3.N):
        assert any(_same_shape(y, c.nonlinear.tensions[:, k]) for y in drawn), f"cable {k + 1}"
    assert any(_same_shape(y, c.linear.tensions[:, 0]) for y in drawn)
    assert all(ax.get_ylim()[0] <= min(l.get_ydata().min() for l in ax.get_lines()) for ax in fig.axes)
    assert all(ax.get_ylim()[1] >= max(l.get_ydata().max() for l in ax.get_lines()) for ax in fig.axes)


def test_modes_and_campbell(capsys, tmp_path, fig3, figures):
    code, out, _ = run_cli(capsys, "modes", "fig3", "--plot", str(tmp_path / "m.png"))
    assert code == 0 and "axial stretch (r1" in out and (tmp_path / "m.png").exists()
    code, out, _ = run_cli(capsys, "campbell", "fig3", "--spin-rates", "0.05:0.95:10", "--log", "--plot",
                           str(tmp_path / "cb.png"))
    assert code == 0 and "no equilibrium" in out and (tmp_path / "cb.png").exists()
    assert "unstable spin-rate ranges: none" in out
    modes_fig, campbell_fig = figures
    # A panel per mode, each titled with its frequency [rad/s], a bar per coordinate of q.
    freqs = linear.linearize(fig3, eqm.solve(fig3)).modes().frequencies
    assert len(modes_fig.axes) == len(freqs) == 8
    for ax, w in zip(modes_fig.axes, freqs, strict=True):
        assert f"{w:.4f}" in ax.get_title() and len(ax.patches) >= 9, ax.get_title()
    # The Campbell diagram: frequency against spin rate over the rates asked for (0.95 rad/s is
    # past the centrifugal limit, 0.8826 rad/s: no point there), one curve per tracked mode.
    (ax,) = campbell_fig.axes
    assert "spin rate" in ax.get_xlabel() and "frequency" in ax.get_ylabel() and ax.get_yscale() == "log"
    rates = np.linspace(0.05, 0.95, 10)
    lines = [line for line in ax.get_lines() if len(line.get_xdata()) == len(rates)]
    spin = [line for line in lines if np.array_equal(line.get_xdata(), line.get_ydata())]
    curves = [line for line in lines if line not in spin]
    assert len(spin) == 1 and len(curves) == 8           # the line frequency = spin rate, and the modes
    for line in curves:
        assert _same_shape(line.get_xdata(), rates)
        y = np.asarray(line.get_ydata(), float)
        assert np.all(np.isnan(y[-1:])) and np.all(y[:-1] > 0)


@pytest.mark.fmu
def test_demo_reproduces_the_paper(capsys, tmp_path, fig3):
    out_dir = tmp_path / "demo"
    code, out, err = run_cli(capsys, "demo", "--out", str(out_dir))
    assert code == 0
    # The long steps say what runs (on stderr, with the files written; results on stdout).
    assert "running Case II (Fig. 5) through the FMU" in err and "sweeping pairs of 300 s runs" in err
    for name in ("CableStation.fmu", "case1.png", "case2.png", "modes.png", "validity.png", "campbell.png"):
        assert (out_dir / name).stat().st_size > 1000, name
    # The printed figures agree with the library.
    e = eqm.solve(fig3)
    R_e = float(re.search(r"R_e = [0-9.]+ m \(([0-9.]+) ft\)", out).group(1))
    assert R_e == pytest.approx(e.separation / FT, rel=5e-6) and R_e == pytest.approx(190.68, abs=0.005)  # %.6g
    number = r"([0-9.e+-]+)"
    found = {k: float(ft) for k, _, ft in
             re.findall(rf"(Case I+) \(Fig. \d\): R starts .*?distance max {number} m \({number} ft\)", out)}
    angles = {k: float(deg) for k, _, deg in
              re.findall(rf"(Case I+) \(Fig. \d\): R starts .*?angles max {number} rad \({number} deg\)", out)}
    # Paper, Fig. 4: Case I "compare quite well"; Fig. 5: Case II "the comparison is poor".
    assert float(found["Case I"]) < 0.05 and float(angles["Case I"]) < 0.1
    assert float(found["Case II"]) > 1.0
    lm = linear.linearize(fig3, e)
    q0, qdot0 = responses.initial_q(e, fig3.scenario("case1"))
    t = responses.time_grid(300.0, 0.1)
    lib = responses.compare(responses.simulate_nonlinear(fig3, e, q0, qdot0, t),
                            responses.simulate_linear(lm, q0, qdot0, t), e)
    assert float(found["Case I"]) == pytest.approx(lib["distance"][0] / FT, rel=1e-3)   # 4 digits printed
    assert "case2: R - R_e = -100.0 % of the stretch" in out
    # the winch and cut steps (issue 11): figures, and the printed post-cut equilibrium is the
    # library's, solved at the spin rate that keeps the run's angular momentum
    for name in ("deploy.png", "cut.png"):
        assert (out_dir / name).stat().st_size > 1000, name
    from cablestation import Station, studies
    r = Station(fig3).simulate("cut1", dt=0.1)
    after = studies.after_cut(fig3, [1], r.H[0][2])
    R_cut = float(re.search(r"new equilibrium .*?R_e = [0-9.]+ m \(([0-9.]+) ft\)", out).group(1))
    assert R_cut == pytest.approx(after.equilibrium.separation / FT, rel=5e-6)
    peak = float(re.search(r"peak tension in the remaining cables ([0-9.]+) N", out).group(1))
    assert peak == pytest.approx(r.tensions[r.t > 10.0][:, 1:].max(), rel=5e-6)
    # the heavy-cable cut (issue 21): its figure, and the printed deflection is the library's
    assert (out_dir / "heavy_cut.png").stat().st_size > 1000
    heavy = dataclasses.replace(fig3, cable_mass=np.full(4, 200.0), segments=np.full(4, 10), declared=None)
    rh = Station(heavy).simulate("cut1", t=np.arange(0.0, 60.05, 0.1))
    bow = float(re.search(r"surviving cables' largest deflection: ([0-9.]+) m", out).group(1))
    assert bow == pytest.approx(rh.deflection[rh.t <= 10.0][:, 1:].max(), rel=5e-4)       # 4 digits printed


def _typo_case(tmp_path):
    from importlib import resources
    text = resources.files("cablestation.cases").joinpath("fig3.toml").read_text()
    path = tmp_path / "typo.toml"
    path.write_text(text.replace("l0 = 118.0", "lo = 118.0", 1))
    return path


MISUSE = [
    (["simulate", "fig3", "--scenario", "case1", "--out", "{tmp}/missing/x.csv"], "--out: the folder"),
    (["simulate", "fig3", "--scenario", "case1", "--out", "{tmp}"], r"--out: .* is a folder; give a file name"),
    (["compare", "fig3", "--scenario", "case1", "--plot", "{tmp}/c.xyz"], "--plot: cannot tell the image format"),
    (["compare", "fig3", "--scenario", "case1", "--plot", "{tmp}/missing/c.png"], "--plot: the folder"),
    (["modes", "fig3", "--plot", "{tmp}/missing/m.png"], "--plot: the folder"),
    (["demo", "--out", "{tmp}/a_file/demo"], "--out: cannot create the folder"),
    (["build-fmu", "fig3", "-o", "{tmp}/x.zip"], r"-o/--out: the FMU's file name must end in .fmu, got '.*x.zip'"),
    (["campbell", "fig3", "--spin-rates", "0.1:0.2"], "--spin-rates: expected A:B:N"),
    (["campbell", "fig3", "--spin-rates=-0.1:0.1:3"], "--spin-rates: 0 is not a spinning equilibrium"),
    (["simulate", "fig3", "--scenario", "case1", "--rtol", "nan"], "rtol: must be a number between"),
    (["simulate", "fig3", "--scenario", "case1", "--dt", "0"], "dt: must be a finite time > 0 s"),
    (["compare", "fig3", "--scenario", "case1", "--t-end", "-5"], "t_end: must be a finite time > 0 s"),
    (["simulate", "fig3", "--scenario", "nope"], r"unknown scenario 'nope' \(known: case1, case2, cut1, deploy\)"),
    (["validity", "fig3", "--scenario", "nope"], "unknown scenario 'nope'"),
    (["equilibrium", "{tmp}/typo.toml"], r"typo.toml: cable\[1\].lo: unknown key \(did you mean 'l0'\?"),
    (["equilibrium", "{tmp}/none.toml"], "cannot read case"),
]


@pytest.mark.parametrize("argv, errmsg", MISUSE)
def test_misuse_gives_one_line_and_a_nonzero_exit(capsys, tmp_path, argv, errmsg):
    (tmp_path / "a_file").write_text("not a folder")
    _typo_case(tmp_path)
    code, out, err = run_cli(capsys, *[a.format(tmp=tmp_path) for a in argv])
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and err.startswith("cablestation: error: "), err
    assert re.search(errmsg, err), err
    assert not (tmp_path / "x.zip").exists()                     # nothing half-made


def test_missing_extras_are_named(capsys, monkeypatch, tmp_path):
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pythonfmu" else real(name, *a))
    code, _, err = run_cli(capsys, "build-fmu", "fig3", "-o", str(tmp_path / "x.fmu"))
    assert code == 2 and "needs the fmu extra (pythonfmu is missing): pip install 'cablestation[fmu]'" in err
    monkeypatch.setitem(__import__("sys").modules, "matplotlib.backend_bases", None)
    code, _, err = run_cli(capsys, "modes", "fig3", "--plot", str(tmp_path / "m.png"))
    assert code == 2 and "--plot: needs matplotlib" in err


def _cli_process(*argv):
    import subprocess
    import sys
    return subprocess.Popen([sys.executable, "-m", "cablestation.cli", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)


@pytest.mark.parametrize("argv, lines", [(["compare", "fig3", "--scenario", "case1", "--t-end", "5", "--json"], 0),
                                         (["simulate", "fig3", "--scenario", "case1"], 1)])
def test_a_closed_pipe_ends_quietly(argv, lines):
    # As `cablestation ... | head`: the reader goes away after `lines` lines.
    p = _cli_process(*argv)
    for _ in range(lines):
        p.stdout.readline()
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait() == 1 and err == ""


def _help(capsys, *argv):
    with pytest.raises(SystemExit) as exit_:
        main([*argv, "--help"])
    assert exit_.value.code == 0
    return capsys.readouterr().out


def _entries(text, section):
    """The entries of a help section ("options:", "positional arguments:"): name -> its text."""
    if f"\n{section}\n" not in text:
        return {}
    body = text.split(f"\n{section}\n", 1)[1].split("\n\n", 1)[0]
    entries, name = {}, None
    for line in body.splitlines():
        if re.match(r"^  \S", line):
            name, _, rest = line.strip().partition("  ")
            entries[name] = rest.strip()
        elif name is not None:
            entries[name] += " " + line.strip()
    return entries


def test_every_option_is_explained_with_its_default(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "250")                  # one line an entry where it fits
    top = _help(capsys)
    assert "Dynamics of a spinning space station" in top
    listed = top.split("\npositional arguments:\n", 1)[1].split("\n\n", 1)[0]
    commands = re.findall(r"^    (\S+)", listed, re.M)             # the COMMAND choices, 4 spaces in
    assert {"equilibrium", "scenarios", "simulate", "compare", "build-fmu", "demo"} <= set(commands), commands
    for name in commands:
        text = _help(capsys, name)
        usage = text.split("\n\n", 1)[0]
        for arg, help_text in _entries(text, "positional arguments:").items():
            assert help_text, (name, arg)
            if arg == "case":
                assert "bundled name (fig3)" in help_text and "TOML case file" in help_text, name
        for opt, help_text in _entries(text, "options:").items():
            assert help_text, (name, opt)
            flag, *metavar = opt.split(" ", 1)
            optional = re.search(rf"\[{re.escape(flag.rstrip(','))}[ \]]", usage)
            if metavar and optional and flag not in ("-h,", "--help"):
                assert "default" in help_text, (name, opt)
    assert "300 s" in _entries(_help(capsys, "simulate"), "options:")["--t-end S"]


def test_scenarios_are_listed_with_their_duration(capsys):
    code, out, _ = run_cli(capsys, "scenarios", "fig3")
    assert code == 0 and "case1: runs 300 s; R starts at 58.2016 m" in out and "case2: runs 300 s" in out


def test_short_commands_import_neither_scipy_nor_pint_unless_needed(tmp_path):
    # Start-up (issue 9): pint only for a case that declares units whose factors are not yet in
    # the unit cache, scipy's solvers not for equilibrium (pint itself imports the top-level
    # scipy package when it is installed).
    import subprocess
    import sys
    from importlib import resources
    text = resources.files("cablestation.cases").joinpath("fig3.toml").read_text()
    si = tmp_path / "si.toml"
    si.write_text(re.sub(r"\[units\]\n(.+\n)+", "", text).replace("spin_rate = 6.0", "spin_rate = 0.1"))
    probe = ("import sys, atexit; from cablestation.cli import main; "
             "atexit.register(lambda: print('scipy.linalg' in sys.modules or 'scipy.integrate' in sys.modules, "
             "'pint' in sys.modules, file=sys.stderr)); "
             "sys.exit(main(sys.argv[1:]))")
    env = {**os.environ, "CABLESTATION_CACHE_DIR": str(tmp_path / "cache")}      # an empty cache
    out = []
    for argv, expect in ((["--version"], "False False"), (["equilibrium", str(si)], "False False"),
                         (["equilibrium", "fig3"], "False True"),       # pint fills the unit cache ...
                         (["equilibrium", "fig3"], "False False")):     # ... which the next process reads
        run = subprocess.run([sys.executable, "-c", probe, *argv], capture_output=True, text=True, env=env)
        assert run.returncode == 0 and run.stderr.strip().splitlines()[-1] == expect, (argv, run.stderr)
        out.append(run.stdout)
    assert out[2] == out[3] and "190.68" in out[3]      # the same numbers from pint and from the cache


@pytest.mark.fmu
def test_build_fmu_writes_the_file_again_and_again(capsys, tmp_path):
    pytest.importorskip("pythonfmu", reason="building the FMU needs pythonfmu (the fmu extra)")
    import zipfile
    out = tmp_path / "new folder" / "Station.fmu"
    for _ in range(2):                      # the second run replaces the first FMU
        code, stdout, err = run_cli(capsys, "build-fmu", "fig3", "-o", str(out))
        assert code == 0 and stdout == "" and f"wrote {out}" in err
    assert zipfile.is_zipfile(out) and "modelDescription.xml" in zipfile.ZipFile(out).namelist()
