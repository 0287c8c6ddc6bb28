"""The command line, including the main job (`cablestation demo`)."""

import json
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


def test_compare_reports_max_and_rms(capsys, tmp_path):
    code, out, _ = run_cli(capsys, "compare", "fig3", "--scenario", "case1", "--json", "--plot",
                           str(tmp_path / "c.png"))
    data = json.loads(out)                               # stdout holds the JSON alone
    assert code == 0 and (tmp_path / "c.png").stat().st_size > 10_000
    assert set(data) == set(responses.PAPER_QUANTITIES)
    assert data["distance"]["max"] / FT < 0.05 and data["distance"]["rms"] <= data["distance"]["max"]


def test_modes_and_campbell(capsys, tmp_path, fig3):
    code, out, _ = run_cli(capsys, "modes", "fig3", "--plot", str(tmp_path / "m.png"))
    assert code == 0 and "axial stretch (r1" in out and (tmp_path / "m.png").exists()
    code, out, _ = run_cli(capsys, "campbell", "fig3", "--spin-rates", "0.05:0.95:10", "--plot",
                           str(tmp_path / "cb.png"))
    assert code == 0 and "no equilibrium" in out and (tmp_path / "cb.png").exists()
    assert "unstable spin-rate ranges: none" in out


def test_demo_reproduces_the_paper(capsys, tmp_path, fig3):
    out_dir = tmp_path / "demo"
    code, out, _ = run_cli(capsys, "demo", "--out", str(out_dir))
    assert code == 0
    for name in ("CableStation.fmu", "case1.png", "case2.png", "modes.png", "validity.png", "campbell.png"):
        assert (out_dir / name).stat().st_size > 1000, name
    # The printed figures agree with the library.
    e = eqm.solve(fig3)
    R_e = float(re.search(r"R_e = ([0-9.]+) ft", out).group(1))
    assert R_e == pytest.approx(e.separation / FT, abs=6e-4) and R_e == pytest.approx(190.68, abs=0.005)
    found = dict(re.findall(r"(Case I+) \(Fig. \d\): R starts .*?distance max ([0-9.]+) ft", out))
    angles = dict(re.findall(r"(Case I+) \(Fig. \d\): R starts .*?angles max ([0-9.]+) deg", out))
    # Paper, Fig. 4: Case I "compare quite well"; Fig. 5: Case II "the comparison is poor".
    assert float(found["Case I"]) < 0.05 and float(angles["Case I"]) < 0.1
    assert float(found["Case II"]) > 1.0
    lm = linear.linearize(fig3, e)
    q0, qdot0 = responses.initial_q(e, fig3.scenario("case1"))
    t = responses.time_grid(300.0, 0.1)
    lib = responses.compare(responses.simulate_nonlinear(fig3, e, q0, qdot0, t),
                           responses.simulate_linear(lm, q0, qdot0, t), e)
    assert float(found["Case I"]) == pytest.approx(lib["distance"][0] / FT, abs=1e-4)
    assert "case2: R - R_e = -100.0 % of the stretch" in out
