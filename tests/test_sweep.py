"""Sweeps on a real dask.distributed LocalCluster (worker processes), results in real Parquet files."""

import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from cablestation import equilibrium as eqm
from cablestation import sweep
from cablestation.caseio import load_case
from cablestation.cli import main
from cablestation.errors import CaseError

from conftest import general_case

pytest.importorskip("dask.distributed")
pq = pytest.importorskip("pyarrow.parquet")

FIG3_TEXT = resources.files("cablestation.cases").joinpath("fig3.toml").read_text()


def write(path, text):
    path.write_text(text)
    return path


def rows_of(path):
    return pq.read_table(path).to_pylist()


def cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def cluster():
    """Two worker processes, one thread each, shared by the tests that only need a cluster.

    Their nannies would restart a worker that crashed, and dask would rerun its tasks: the
    same worker processes must be there at the end, so that no crash goes unseen."""
    from dask.distributed import Client, LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as c:
        with Client(c.scheduler_address) as client:
            pids = set(client.run(os.getpid).values())
        yield c
        with Client(c.scheduler_address) as client:
            assert set(client.run(os.getpid).values()) == pids, "a worker of the shared cluster died and was restarted"


# ----------------------------------------------------------------------------- the sweep file
@pytest.mark.parametrize("text, errmsg", [
    ('case = "fig3"\nspin = 3\n[grid]\nspin_rate = { values = [0.1] }', r"spin: unknown key"),
    ('case = "fig3"\n[grid]\n"cable[5].AE" = { values = [1.0] }',
     r'grid\."cable\[5\]\.AE": cable .*out of range 1\.\.4'),
    ('case = "fig3"\n[grid]\n"body1.volume" = { values = [1.0] }', r"grid\.\"body1\.volume\": unknown parameter"),
    ('case = "fig3"\n[grid]\nspin_rate = { start = 1, stop = 2 }', r"grid\.spin_rate: expected \{ start"),
    ('case = "fig3"\n[grid]\nspin_rate = { values = [] }', r"grid\.spin_rate\.values: expected a non-empty list"),
    ('case = "fig3"\n[grid]\n"scenario.rates[1]" = { values = [0.1] }', r"needs a scenario"),
    ('case = "fig3"\nscenario = "case9"\n[grid]\nspin_rate = { values = [0.1] }', r"unknown scenario 'case9'"),
    ('case = "fig3"\n[random]\nn = 5\n"body2.mass" = { uniform = [1.0, 2.0] }', r"random\.seed: missing"),
    ('case = "fig3"\n[random]\nn = 0\nseed = 1\n"body2.mass" = { normal = [1.0, -2.0] }',
     r"random\.n: must be a whole number >= 1.*\n.*standard deviation must be >= 0"),
    ('case = "fig3"\n[units]\nforce = "kg"\n[grid]\n"cable[*].AE" = { values = [1.0] }',
     r"units\.force: 'kg' is not a unit of force"),
    ('case = "nosuch.toml"\n[grid]\nspin_rate = { values = [0.1] }', r"case: cannot read"),
    ('case = "fig3"\n[grid]\nspin_rate = { values = [0.1] }\n[random]\nn = 2\nseed = 1\n'
     'spin_rate = { uniform = [0.1, 0.2] }', r"swept twice"),
    ('case = "fig3"\n[grid]\n"cable[*].l0" = { values = [30.0] }\n"cable[2].l0" = { values = [31.0] }',
     r"sets the same entry as 'cable\[\*\]\.l0'"),
    ('case = "fig3"\n', r"nothing to sweep"),
    ('case = "fig3"\nscenario = "case1"\nt_end = 1.0\ndt = 2.0\n[grid]\nspin_rate = { values = [0.1] }',
     r"dt: must not exceed t_end"),
])
def test_bad_sweep_file_is_refused_naming_the_key(tmp_path, text, errmsg):
    with pytest.raises(CaseError, match=errmsg):
        sweep.load_sweep(write(tmp_path / "bad.toml", text))


def test_bad_sweep_file_stops_the_command_before_anything_runs(capsys, tmp_path, monkeypatch):
    from cablestation.sweep import driver
    started = []
    monkeypatch.setattr(driver, "_start_client", lambda *args: started.append(args))
    path = write(tmp_path / "bad.toml", 'case = "fig3"\n[grid]\n"cable[9].AE" = { values = [1.0] }')
    out = tmp_path / "r.parquet"
    code, stdout, err = cli(capsys, "sweep", path, "--out", out)
    assert code == 2 and "cable[9].AE" in err and "out of range" in err and stdout == ""
    assert "Traceback" not in err and not out.exists() and not Path(str(out) + ".parts").exists()
    assert started == []                            # no cluster was started
    code, _, err = cli(capsys, "sweep", write(tmp_path / "ok.toml", 'case = "fig3"\n[grid]\nspin_rate = '
                                              '{ values = [0.1] }'), "--out", out, "--plot", "spin_rate", "-",
                       "nosuch", tmp_path / "p.png")
    assert code == 2 and "'nosuch' is not a result column" in err and not out.exists()


def test_points_units_and_draws(tmp_path):
    path = write(tmp_path / "s.toml", """
case = "fig3"
scenario = "case1"
t_end = 2.0
[units]
angle = "deg"
force = "lbf"
mass = "lb"
[grid]
spin_rate = { start = 2.0, stop = 6.0, num = 3 }
"cable[*].AE" = { values = [50000.0, 70000.0] }
"body1.inertia[1,2]" = { values = [0.0, 1000.0] }
[random]
n = 4
seed = 3
"scenario.rates[1]" = { normal = [0.1, 0.02] }
"body2.mass" = { uniform = [100000.0, 180000.0] }
""")
    s = sweep.load_sweep(path)
    fig3 = load_case("fig3")
    ids, values = s.points()
    assert s.size == 3 * 2 * 2 * 4 == len(ids) and np.array_equal(ids, np.arange(48))
    assert s.names == ("spin_rate", "cable[*].AE", "body1.inertia[1,2]", "scenario.rates[1]", "body2.mass")
    # Grid values in the sweep's units, converted as a case file's: 50000 lbf is fig3's AE exactly.
    AE = np.unique(values[:, 1])
    assert AE[0] == fig3.AE[0] and AE[1] == pytest.approx(fig3.AE[0] * 70000 / 50000, rel=1e-15)
    assert np.allclose(np.unique(values[:, 0]), np.radians([2.0, 4.0, 6.0]), rtol=1e-15)
    # Every grid point gets the same four draws (common random numbers), reproducibly.
    draws = values[:, 3:].reshape(12, 4, 2)
    assert np.all(draws == draws[0]) and np.array_equal(sweep.load_sweep(path).points()[1], values)
    rng = np.random.default_rng(3)
    assert np.allclose(draws[0, :, 0], np.radians(rng.normal(0.1, 0.02, 4)), rtol=1e-15)   # deg/s -> rad/s
    assert np.allclose(draws[0, :, 1], 0.45359237 * rng.uniform(1e5, 1.8e5, 4), rtol=1e-15)  # lb, exact factor
    case, sc = s.design(values[47])
    assert np.all(case.AE == values[47, 1]) and case.Omega == values[47, 0]
    assert case.body1.inertia[0, 1] == case.body1.inertia[1, 0] == values[47, 2]     # kg m^2 (not declared)
    assert sc.rates[0] == values[47, 3] and np.array_equal(sc.rates[1:], fig3.scenario("case1").rates[1:])
    assert case.body2.mass == values[47, 4] and s.t_end == 2.0
    mc = sweep.load_sweep(write(tmp_path / "mc.toml", 'case = "fig3"\n[random]\nn = 5\nseed = 2\n'
                                '"body2.mass" = { uniform = [1.0, 2.0] }'))
    ids, values = mc.points()
    assert values.shape == (5, 1) and np.array_equal(values[:, 0], np.random.default_rng(2).uniform(1.0, 2.0, 5))
    grid_only = sweep.load_sweep(write(tmp_path / "g.toml", 'case = "fig3"\n[grid]\nspin_rate = '
                                       '{ values = [0.1, 0.2] }'))
    assert grid_only.points()[1].tolist() == [[0.1], [0.2]]


def test_invalid_design_is_a_case_error_as_in_a_case_file(tmp_path):
    s = sweep.load_sweep(write(tmp_path / "s.toml", 'case = "fig3"\n[grid]\n"cable[2].AE" = { values = [-5.0] }'))
    rows = sweep.run_chunk(s, *s.points())
    assert rows[0]["error"] == "fig3: cable[2].AE: must be > 0, got -5.0" and "separation" not in rows[0]


def test_a_point_past_its_time_limit_is_recorded_and_the_next_one_runs(tmp_path, monkeypatch):
    timers = []

    class Watchdog(threading.Timer):            # each point's watchdog, and whether it fired
        def __init__(self, interval, function, args=None, kwargs=None):
            def fire(*a, **k):
                self.fired = True
                return function(*a, **k)
            super().__init__(interval, fire, args, kwargs)
            self.fired = False
            timers.append(self)
    monkeypatch.setattr(threading, "Timer", Watchdog)
    s = sweep.load_sweep(write(tmp_path / "s.toml", """
case = "fig3"
scenario = "case1"
t_end = 300000.0
[units]
angle = "deg"
[grid]
spin_rate = { values = [6.0, 60.0] }
"""))
    rows = sweep.run_chunk(s, *s.points(), timeout=0.3)
    assert rows[0]["error"] == "timed out after 0.3 s"
    assert "max_tension" not in rows[0]              # stopped before its responses were done
    assert rows[0]["separation"] == pytest.approx(58.1205, abs=1e-4)   # equilibrium columns kept
    assert "no equilibrium" in rows[1]["error"]
    for timer in timers:
        timer.join(timeout=10)
    # The first point's watchdog fired; the second point's, cancelled when it ended, never does.
    assert [(t.is_alive(), t.fired) for t in timers] == [(False, True), (False, False)]


def test_progress_line(monkeypatch):
    stream = io.StringIO()
    p = sweep.Progress(100, stream)
    monkeypatch.setattr(time, "perf_counter", lambda: p.start + 10.0)
    p.update(50, failed=3)
    assert stream.getvalue() == "[############            ] 50/100 points, 3 failed, 5 points/s, ETA 10s\n"


# ----------------------------------------------------------------------------- on a cluster
def _case_with(text, replacements):
    for old, new in replacements:
        assert old in text
        text = text.replace(old, new)
    return text


def _check_rows_against_cli(capsys, tmp_path, rows, case_file_for):
    """Each row against `cablestation equilibrium --json` and `linearize --json` of its design."""
    for row in rows:
        assert row["error"] is None, row["error"]
        path = case_file_for(row)
        code, out, _ = cli(capsys, "equilibrium", path, "--json")
        e = json.loads(out)
        code2, out2, _ = cli(capsys, "linearize", path, "--json")
        lin = json.loads(out2)
        assert code == code2 == 0
        # Same inputs to the last bit by two routes (TOML edited and loaded, or parameters set
        # on the loaded case): equal to round-off.
        assert row["separation"] == pytest.approx(e["separation"], rel=1e-12)
        assert row["tension_min"] == pytest.approx(min(e["tensions"]), rel=1e-12)
        assert row["tension_max"] == pytest.approx(max(e["tensions"]), rel=1e-12)
        assert row["freq_min"] == pytest.approx(lin["frequencies"][0], rel=1e-12)
        assert row["freq_max"] == pytest.approx(lin["frequencies"][-1], rel=1e-12)
        # growth_max from the printed M, C, K: the largest real part once the two zero
        # eigenvalues of the rigid turn about z are set aside.
        M, C, K = (np.array(lin[k]) for k in ("M", "C", "K"))
        A = np.block([[np.zeros((9, 9)), np.eye(9)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
        lam = np.linalg.eigvals(A)
        rest = lam[np.argsort(np.abs(lam))[2:]]
        assert row["growth_max"] == pytest.approx(rest.real.max(), abs=1e-9 * np.abs(lam).max())
        assert lin["unstable"] == (row["growth_max"] > 1e-7 * np.abs(lam).max())


def test_grid_rows_equal_equilibrium_and_linearize(capsys, tmp_path, cluster):
    path = fig3_grid(tmp_path / "grid.toml", """
spin_rate = { values = [3.0, 6.0, 9.0] }
"cable[*].AE" = { values = [30000.0, 50000.0, 80000.0] }
""")
    out = tmp_path / "grid.parquet"
    code, _, err = cli(capsys, "sweep", path, "--out", out, "--scheduler", cluster.scheduler_address, "--quiet")
    assert code == 0 and "9 points (0 with an error)" in err
    rows = rows_of(out)
    assert [r["point"] for r in rows] == list(range(9))
    design = [(W, AE) for W in (3.0, 6.0, 9.0) for AE in (30000.0, 50000.0, 80000.0)]     # C order
    lbf = 4.4482216152605                                   # N, exact by definition
    assert np.allclose([(r["spin_rate"], r["cable[*].AE"]) for r in rows],
                       [(np.radians(W), AE * lbf) for W, AE in design], rtol=1e-15, atol=0)

    def case_file(row):
        W, AE = design[row["point"]]
        return write(tmp_path / f"d{row['point']}.toml",
                     _case_with(FIG3_TEXT, [("spin_rate = 6.0", f"spin_rate = {W!r}"),
                                            ("AE = 50000.0", f"AE = {AE!r}")]))

    _check_rows_against_cli(capsys, tmp_path, rows, case_file)
    meta = json.loads(pq.read_schema(out).metadata[b"cablestation.sweep"])
    assert meta["sweep_file"] == path.read_text() and meta["case_file"] == FIG3_TEXT
    assert meta["versions"]["cablestation"] and meta["versions"]["dask"] and meta["units"]["spin_rate"] == "rad/s"


def _toml(d, prefix=""):
    """A small TOML writer for case dicts (numbers, strings, lists; tables; arrays of tables)."""
    lines, tables = [], []
    for k, v in d.items():
        if isinstance(v, dict):
            tables.append(f"\n[{prefix}{k}]\n" + _toml(v, f"{prefix}{k}."))
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            tables += [f"\n[[{prefix}{k}]]\n" + _toml(t) for t in v]
        else:
            lines.append(f"{k} = {json.dumps(v) if not isinstance(v, bool) else str(v).lower()}")
    return "\n".join(lines) + "\n" + "".join(tables)


def test_monte_carlo_rows_of_a_generated_case_equal_the_cli(capsys, tmp_path, cluster):
    g = general_case()
    base = {"name": "general", "tension_only": False, "spin_rate": g.Omega,
            "body1": {"mass": g.body1.mass, "inertia": g.body1.inertia.tolist()},
            "body2": {"mass": g.body2.mass, "inertia": g.body2.inertia.tolist()},
            "cable": [{"a": g.a[k].tolist(), "b": g.b[k].tolist(), "AE": float(g.AE[k]), "l0": float(g.l0[k])}
                      for k in range(g.N)]}
    write(tmp_path / "general.toml", _toml(base))
    path = write(tmp_path / "mc.toml", """
case = "general.toml"
[grid]
"body1.inertia[1,2]" = { values = [0.0, 20000.0] }
[random]
n = 3
seed = 7
"body2.mass" = { uniform = [15000.0, 21000.0] }
"cable[3].l0" = { normal = [35.8, 0.05] }
"cable[*].damping" = { uniform = [0.0, 50.0] }
""")
    out = tmp_path / "mc.parquet"
    result = sweep.run(sweep.load_sweep(path), out, scheduler=cluster.scheduler_address, quiet=True)
    assert (result.total, result.computed, result.failed) == (6, 6, 0)
    rows = rows_of(out)

    def case_file(row):
        d = json.loads(json.dumps(base))
        d["body1"]["inertia"][0][1] = d["body1"]["inertia"][1][0] = row["body1.inertia[1,2]"]
        d["body2"]["mass"] = row["body2.mass"]
        d["cable"][2]["l0"] = row["cable[3].l0"]
        for c in d["cable"]:
            c["damping"] = row["cable[*].damping"]
        return write(tmp_path / f"g{row['point']}.toml", _toml(d))

    _check_rows_against_cli(capsys, tmp_path, rows, case_file)
    assert len({r["body2.mass"] for r in rows}) == 3 and rows[0]["body2.mass"] == rows[3]["body2.mass"]


def test_point_beyond_the_centrifugal_limit_is_an_error_the_rest_succeed(capsys, tmp_path):
    path = write(tmp_path / "lim.toml", """
case = "fig3"
scenario = "case1"
t_end = 5.0
[units]
angle = "deg"
[grid]
spin_rate = { values = [4.0, 6.0, 60.0, 8.0] }
""")
    out = tmp_path / "lim.parquet"
    code, _, err = cli(capsys, "sweep", path, "--out", out, "--workers", "2", "--plot", "spin_rate", "-",
                       "linear_error", tmp_path / "line.png")
    assert code == 0 and "4 points (1 with an error)" in err
    assert "points/s" in err and "ETA" in err and "1 failed" in err           # the progress bar
    rows = rows_of(out)
    limit = eqm.centrifugal_limit(load_case("fig3"))
    bad = [r for r in rows if r["spin_rate"] > limit]
    assert len(bad) == 1 and "no equilibrium" in bad[0]["error"] and "centrifugal limit" in bad[0]["error"]
    assert bad[0]["separation"] is None and bad[0]["spin_limit"] == pytest.approx(limit, rel=1e-15)
    good = [r for r in rows if r["spin_rate"] < limit]
    assert len(good) == 3
    for r in good:
        assert r["error"] is None
        assert all(np.isfinite(r[c]) for c in sweep.EQUILIBRIUM_COLUMNS + sweep.RESPONSE_COLUMNS)
        assert r["energy_drift"] < 1e-8                  # undamped: energy conserved to the tolerance
    # The nominal design's linear error is `cablestation compare`'s distance error.
    code, out_json, _ = cli(capsys, "compare", "fig3", "--scenario", "case1", "--t-end", "5", "--json")
    nominal = next(r for r in good if r["spin_rate"] == pytest.approx(np.radians(6.0), rel=1e-15))
    assert nominal["linear_error"] == pytest.approx(json.loads(out_json)["distance"]["max"], rel=1e-12)
    assert (tmp_path / "line.png").stat().st_size > 10_000
    code, _, err = cli(capsys, "sweep", path, "--out", out, "--quiet", "--plot", "spin_rate", "-", "max_angle",
                       tmp_path / "again.png")
    assert code == 0 and "0 computed" in err and "points/s" not in err    # finished: nothing to compute


def test_heat_map_and_a_different_sweep_refused_on_resume(capsys, tmp_path, cluster):
    path = fig3_grid(tmp_path / "map.toml", """
spin_rate = { start = 10.0, stop = 70.0, num = 7 }
"cable[*].AE" = { values = [25000.0, 50000.0, 100000.0] }
""")
    out = tmp_path / "map.parquet"
    code, _, err = cli(capsys, "sweep", path, "--out", out, "--scheduler", cluster.scheduler_address, "--quiet",
                       "--plot", "spin_rate", "cable[*].AE", "freq_max", tmp_path / "map.png")
    assert code == 0 and (tmp_path / "map.png").stat().st_size > 20_000
    rows = rows_of(out)
    for r in rows:       # the invalid points are exactly those at or past each design's limit
        assert (r["error"] is not None) == (r["spin_rate"] >= r["spin_limit"])
    write(path, path.read_text().replace("num = 7", "num = 8"))
    code, _, err = cli(capsys, "sweep", path, "--out", out, "--scheduler", cluster.scheduler_address)
    assert code == 2 and "holds the results of a different sweep" in err


def fig3_grid(path, grid):
    """A sweep file of fig3 over the [grid] lines given, in degrees and pounds-force."""
    return write(path, '\ncase = "fig3"\n[units]\nangle = "deg"\nforce = "lbf"\n[grid]' + grid)


def spin_sweep(path, num):
    """A sweep file of num spin rates from 3 to 9 deg/s, 100 s of Case I each."""
    return write(path, f"""
case = "fig3"
scenario = "case1"
t_end = 100.0
[units]
angle = "deg"
[grid]
spin_rate = {{ start = 3.0, stop = 9.0, num = {num} }}
""")


def _parts(out):
    parts = Path(str(out) + ".parts")
    return sorted(parts.glob("*.parquet")) if parts.is_dir() else []


def test_killed_sweep_resumes_without_missing_or_doubled_points(tmp_path):
    path = spin_sweep(tmp_path / "kill.toml", 40)
    out = tmp_path / "kill.parquet"
    proc = subprocess.Popen([sys.executable, "-m", "cablestation.cli", "sweep", str(path), "--out", str(out),
                             "--workers", "2", "--chunk", "2", "--quiet"], start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while len(_parts(out)) < 3 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)          # the command, its cluster and its workers, at once
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()
    saved = {r["point"] for p in _parts(out) for r in rows_of(p)}
    assert 6 <= len(saved) < 40 and not out.exists()           # killed mid-sweep, after some chunks
    before = {r["point"]: r for p in _parts(out) for r in rows_of(p)}
    result = sweep.run(sweep.load_sweep(path), out, workers=2, chunk=2, quiet=True)
    assert (result.resumed, result.computed, result.total, result.failed) == (len(saved), 40 - len(saved), 40, 0)
    rows = rows_of(out)
    assert [r["point"] for r in rows] == list(range(40))         # each point exactly once, in order
    assert not Path(str(out) + ".parts").exists()
    for pid, r in before.items():                                # the saved rows were kept as they were
        assert rows[pid] == r
    s = sweep.load_sweep(path)
    again = sweep.run_chunk(s, [5], s.points()[1][[5]])[0]     # and a resumed row is what a point gives
    assert again["error"] is None and rows[5]["error"] is None
    numbers = [k for k in again if k not in ("seconds", "error")]
    assert [again[k] for k in numbers] == pytest.approx([rows[5][k] for k in numbers], rel=1e-12)


def test_a_killed_worker_is_replaced_and_its_points_recomputed(tmp_path):
    from dask.distributed import Client, LocalCluster
    path = spin_sweep(tmp_path / "w.toml", 30)
    out = tmp_path / "w.parquet"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as c, \
            Client(c) as client:
        pids = client.run(os.getpid)
        result = {}
        thread = threading.Thread(target=lambda: result.update(
            run=sweep.run(sweep.load_sweep(path), out, scheduler=c.scheduler_address, chunk=2, quiet=True)))
        thread.start()
        deadline = time.monotonic() + 120
        while len(_parts(out)) < 2 and thread.is_alive() and time.monotonic() < deadline:
            time.sleep(0.05)
        victim = sorted(pids.values())[0]
        os.kill(victim, signal.SIGKILL)
        killed_at = len({r["point"] for p in _parts(out) for r in rows_of(p)})
        thread.join(timeout=300)
        assert not thread.is_alive()
        client.wait_for_workers(2, timeout=60)
        after = client.run(os.getpid)
    assert killed_at < 30 and victim not in after.values() and len(after) == 2    # the nanny started a new one
    rows = rows_of(out)
    assert [r["point"] for r in rows] == list(range(30)) and all(r["error"] is None for r in rows)
    assert result["run"].computed == 30


def test_a_cluster_started_with_the_readme_commands(capsys, tmp_path):
    """`dask scheduler` and `dask worker ADDRESS`, as docs/sweeps.md starts them, then --scheduler."""
    dask_cli = Path(sys.executable).with_name("dask")
    if not dask_cli.exists():
        pytest.skip(f"no dask command beside {sys.executable}")
    info = tmp_path / "scheduler.json"
    # The workers import the cablestation under test (this checkout), whatever is installed.
    root = str(Path(__file__).resolve().parent.parent)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))}
    procs = [subprocess.Popen([str(dask_cli), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(info)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              env=env)]
    try:
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        procs.append(subprocess.Popen([str(dask_cli), "worker", address, "--nworkers", "2", "--nthreads", "1",
                                       "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      env=env))
        path = write(tmp_path / "remote.toml", 'case = "fig3"\n[units]\nangle = "deg"\n[grid]\n'
                                               'spin_rate = { values = [3.0, 6.0, 60.0] }')
        out = tmp_path / "remote.parquet"
        code, _, err = cli(capsys, "sweep", path, "--out", out, "--scheduler", address, "--quiet")
        assert code == 0 and "3 points (1 with an error)" in err
        assert [r["error"] is None for r in rows_of(out)] == [True, True, False]
    finally:
        for p in reversed(procs):
            p.terminate()
            p.wait(timeout=60)


# ----------------------------------------------------------------------------- the FMU engine
@pytest.mark.fmu
def test_fmu_engine_gives_the_library_columns(tmp_path, cluster):
    pytest.importorskip("fmpy")
    pytest.importorskip("pythonfmu")
    path = write(tmp_path / "e.toml", """
case = "fig3"
scenario = "case1"
t_end = 20.0
[units]
angle = "deg"
[grid]
spin_rate = { values = [4.0, 6.0, 60.0] }
"cable[1].damping" = { values = [0.0, 200.0] }
""")
    from dask.distributed import Client, LocalCluster

    from cablestation.sweep import fmu_engine
    s = sweep.load_sweep(path)
    lib = sweep.run(s, tmp_path / "lib.parquet", scheduler=cluster.scheduler_address, quiet=True)
    # The FMU runs on a worker of its own, so that its counters below are this sweep's alone.
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0") as own:
        fmu = sweep.run(s, tmp_path / "fmu.parquet", engine="fmu", scheduler=own.scheduler_address, quiet=True)
        with Client(own.scheduler_address) as client:
            counts = client.run(lambda: [(v.extractions, v.instantiations, v.initializations)
                                         for v in fmu_engine._INSTANCES.values()])
    assert lib.failed == fmu.failed == 2
    a, b = rows_of(tmp_path / "lib.parquet"), rows_of(tmp_path / "fmu.parquet")
    for x, y in zip(a, b, strict=True):
        assert x["point"] == y["point"]
        if x["error"] is not None:
            # Past the centrifugal limit both say so; the FMU through its initialisation log.
            assert "centrifugal limit" in x["error"] and "centrifugal limit" in y["error"]
            continue
        assert y["error"] is None
        # The FMU's core solves the same equations (its own port of them): to round-off. The
        # largest growth rate is zero but for round-off (undamped or damped, no instability), so
        # it agrees to round-off of the eigenvalues' scale, the largest frequency.
        for c in sweep.EQUILIBRIUM_COLUMNS:
            if c == "growth_max":
                assert y[c] == pytest.approx(x[c], abs=1e-12 * x["freq_max"]), c
            else:
                assert y[c] == pytest.approx(x[c], rel=1e-12, abs=1e-18), c
        # Responses: both integrate at rtol 1e-10; lengths to rtol x separation, angles to rtol
        # x the motion, the relative energy drift is itself an integration error (< 1e-8 each).
        tol = 1e-8
        assert y["linear_error"] == pytest.approx(x["linear_error"], abs=tol * x["separation"])
        assert y["max_angle"] == pytest.approx(x["max_angle"], rel=tol)
        assert y["max_tension"] == pytest.approx(x["max_tension"], rel=tol)
        assert y["slack_fraction"] == x["slack_fraction"]
        assert y["energy_drift"] == pytest.approx(x["energy_drift"], abs=tol)
        if x["cable[1].damping"] == 0:
            assert x["energy_drift"] < tol and y["energy_drift"] < tol
        else:                                     # a damped cable takes energy out
            assert x["energy_drift"] > 1e3 * tol
    # One extraction and one instance (a failed initialisation is fmi2Error: the instance is
    # reset, not remade), and an initialisation per run: 3 for each of the 4 good points (one
    # to read the equilibrium, case1 having a separation, then the nonlinear and the linear
    # run), 1 for each of the 2 failures. A worker that crashed and was restarted by its nanny
    # (dask reruns its tasks) would have lost these counts.
    assert list(counts.values()) == [[(1, 1, 4 * 3 + 2 * 1)]]


# ----------------------------------------------------------------------------- scenarios with winches and cuts
SCHEDULED = """
case = "fig3"
scenario = "{scenario}"
t_end = 60.0
[units]
angle = "deg"
force = "lbf"
[grid]
spin_rate = {{ values = [5.0, 6.0] }}
"cable[*].AE" = {{ values = [40000.0, 50000.0] }}
"""


def _simulated(row, scenario):
    """Station.simulate of a row's design, built here from fig3 (not through the sweep file)."""
    import dataclasses

    from cablestation import Station
    design = dataclasses.replace(load_case("fig3"), Omega=row["spin_rate"], AE=np.full(4, row["cable[*].AE"]))
    st = Station(design)
    r = st.simulate(scenario, t_end=60.0)
    E = r.energy
    return {"max_tension": r.tensions.max(), "energy_drift": np.abs(E - E[0]).max() / abs(E[0]),
            "slack_fraction": np.mean(((r.tensions <= 0) & ~r.cut).any(axis=1)),
            "separation": st.equilibrium.separation}


@pytest.mark.parametrize("engine", ["library", pytest.param("fmu", marks=[pytest.mark.fmu, pytest.mark.slow])])
@pytest.mark.parametrize("scenario", ["cut1", "deploy"])
def test_a_sweep_runs_its_scenarios_winches_and_cuts_as_simulate_does(tmp_path, cluster, engine, scenario):
    if engine == "fmu":
        pytest.importorskip("fmpy")
        pytest.importorskip("pythonfmu")
    s = sweep.load_sweep(write(tmp_path / "s.toml", SCHEDULED.format(scenario=scenario)))
    out = tmp_path / "s.parquet"
    result = sweep.run(s, out, engine=engine, scheduler=cluster.scheduler_address, quiet=True)
    assert (result.computed, result.failed) == (4, 0)
    rows = rows_of(out)
    assert "linear_error" not in rows[0]              # the linear model takes no winch or cut
    for row in rows:
        ref = _simulated(row, scenario)
        # Both integrate at rtol 1e-10 (the FMU with its own steps and atol): far within 1e-6.
        for k in ("max_tension", "separation"):
            assert row[k] == pytest.approx(ref[k], rel=1e-6), k
        assert row["energy_drift"] == pytest.approx(ref["energy_drift"], rel=1e-6)
        assert row["slack_fraction"] == ref["slack_fraction"]
    if scenario == "cut1":
        # The figures (fig3, cut1, 60 s): `cablestation simulate` gives 10,267 N and 7,619 N
        # where the sweep that dropped the cut gave 5,773 N and 4,624 N.
        by_design = {(round(np.degrees(r["spin_rate"]), 9), round(r["cable[*].AE"] / 4.4482216152605)): r
                     for r in rows}
        assert by_design[(6.0, 50000)]["max_tension"] == pytest.approx(10267, abs=0.5)
        assert by_design[(5.0, 40000)]["max_tension"] == pytest.approx(7619, abs=0.5)


def test_sweeping_the_length_of_a_winched_cable_is_refused(tmp_path):
    text = 'case = "fig3"\nscenario = "deploy"\n[grid]\n"cable[2].l0" = { values = [30.0] }\n'
    with pytest.raises(CaseError, match=r'grid\."cable\[2\]\.l0": the winch of scenario .deploy. sets the unstretched '
                                        r"length of cable 2 during the run"):
        sweep.load_sweep(write(tmp_path / "w.toml", text))


# ----------------------------------------------------------------------------- the orbit (issue 20)
ORBITING = """
case = "fig3"
scenario = "case1"
t_end = 60.0
[grid]
"orbit.rate" = { values = [0.0, 0.00113] }
"orbit.tilt" = { values = [0.5236] }
"""


@pytest.mark.parametrize("engine", ["library", pytest.param("fmu", marks=[pytest.mark.fmu, pytest.mark.slow])])
def test_a_sweep_puts_its_points_on_the_orbit_they_name(tmp_path, cluster, engine):
    import dataclasses

    from cablestation import Station
    from cablestation.case import Orbit

    s = sweep.load_sweep(write(tmp_path / "o.toml", ORBITING))
    out = tmp_path / "o.parquet"
    result = sweep.run(s, out, engine=engine, scheduler=cluster.scheduler_address, quiet=True)
    assert (result.computed, result.failed) == (2, 0)
    rows = rows_of(out)
    assert "linear_error" not in rows[0]              # the linear model is the orbit-free system's
    tensions = []
    for row in rows:
        orbit = Orbit(row["orbit.rate"], row["orbit.tilt"], 0.0)
        r = Station(dataclasses.replace(load_case("fig3"), orbit=orbit)).simulate("case1", t_end=60.0)
        assert row["max_tension"] == pytest.approx(r.tensions.max(), rel=1e-6)
        J = r.jacobi                                  # the orbit's invariant, what energy_drift measures there
        assert row["energy_drift"] == pytest.approx(np.abs(J - J[0]).max() / abs(J[0]), rel=1e-3, abs=1e-15)
        tensions.append(row["max_tension"])
    assert tensions[0] != tensions[1]                 # the orbit changes the motion


def test_an_orbit_parameter_is_read_in_the_sweeps_units(tmp_path):
    text = 'case = "fig3"\nscenario = "case1"\n[units]\nangle = "deg"\n[grid]\n"orbit.tilt" = { values = [30.0] }\n'
    s = sweep.load_sweep(write(tmp_path / "u.toml", text))
    case, scenario = s.design(np.array([np.radians(30.0)]))
    assert case.orbit_for(scenario).tilt == pytest.approx(np.radians(30.0), rel=1e-15)
    assert s.grid["orbit.tilt"][0] == pytest.approx(np.radians(30.0), rel=1e-15)
