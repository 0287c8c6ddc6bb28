"""The native FMU with heavy cables (docs/cables.md): the segments fixed at build, the cable
masses parameters lumped at initialisation, the nodes Model Exchange's states.

The reference is the library (Station: equilibrium.solve, linear.linearize, simulate), never the
FMU itself; the hosts are fmpy (Co-Simulation and Model Exchange with CVode), fmuCheck and
OMSimulator with every Python hidden, and the win64 DLL under wine.
"""

import dataclasses
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import hosts
import nopython
import numpy as np
import pytest

from cablestation import Station
from cablestation.case import Cut, Scenario, Winch
from cablestation.caseio import load_case

fmpy = pytest.importorskip("fmpy")
pytestmark = pytest.mark.fmu

FIG3 = load_case("fig3")
RUNNER = Path(__file__).with_name("fmu_runner.py")
NATIVE_DIR = Path(__file__).with_name("native")


def heavy(case, mass, segments, **changes):
    """``case`` with cables of ``mass`` [kg] in ``segments`` (arrays allowed), lumped anew."""
    return dataclasses.replace(case, cable_mass=np.broadcast_to(np.asarray(mass, float), (case.N,)).copy(),
                               segments=np.broadcast_to(np.asarray(segments), (case.N,)).copy(), declared=None,
                               **changes)


# fig3 with 200 kg cables in 4 segments: 12 nodes, 92 states, q of 45
HEAVY = heavy(FIG3, 200.0, 4, name="fig3_200kg_x4")


def mixed_case():
    """A lopsided design beyond fig3: 3 cables of 5, 1 (massless) and 3 segments, unequal masses,
    damping, products of inertia, two-sided cables, its own spin rate."""
    from conftest import general_case

    g = general_case(tension_only=False)
    keep = [0, 1, 3]
    base = dataclasses.replace(g, a=g.a[keep], b=g.b[keep], AE=g.AE[keep], l0=g.l0[keep],
                               damping=np.array([40.0, 0.0, 25.0]), Omega=0.15, name="mixed")
    return heavy(base, [120.0, 0.0, 35.0], [5, 1, 3])


MIXED = mixed_case()


@pytest.fixture(scope="session")
def heavy_fmu(tmp_path_factory):
    from cablestation.fmu import build, engine, native

    reason = native.missing()
    if reason:
        pytest.skip(f"the native FMU cannot be built here: {reason}")
    path = build(HEAVY, tmp_path_factory.mktemp("heavy") / "Heavy.fmu", scenario="case1", engine="native")
    assert engine(path) == "native"
    return path


@pytest.fixture(scope="session")
def mixed_fmu(tmp_path_factory):
    from cablestation.fmu import build, native

    reason = native.missing()
    if reason:
        pytest.skip(f"the native FMU cannot be built here: {reason}")
    return build(MIXED, tmp_path_factory.mktemp("mixed") / "Mixed.fmu", scenario=None, engine="native")


def run(scenario, path, args=None):
    """A fresh process drives the FMU with fmpy (tests/fmu_runner.py) and must exit normally."""
    import json

    proc = subprocess.run([sys.executable, str(RUNNER), scenario, str(path), json.dumps(args or {})],
                          capture_output=True, text=True, timeout=900)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert lines, f"runner produced no result (exit {proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    assert proc.returncode == 0, f"runner exit {proc.returncode}:\n{proc.stderr}"
    return json.loads(lines[-1][len("RESULT "):])


def initialized_values(path, names, start_values=None):
    """The FMU's values of ``names`` after initialisation (fmpy, this process)."""
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(path))
    vr = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
    unzipped = fmpy.extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="heavy")
    try:
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        for name, value in (start_values or {}).items():
            ref, kind = vr[name]
            (fmu.setBoolean if kind == "Boolean" else fmu.setReal)([ref], [value])
        fmu.exitInitializationMode()
        values = np.array(fmu.getReal([vr[n][0] for n in names]))
        fmu.terminate()
    finally:
        fmu.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)
    return values


def matrix_names(name, dim):
    return [f"{name}[{i + 1},{j + 1}]" for i in range(dim) for j in range(dim)]


def equilibrium_names(case):
    n, counts = case.N, [int(M) - 1 if m > 0 else 0 for m, M in zip(case.cable_mass, case.segments, strict=True)]
    names = [f"eq.{v}[{i + 1}]" for v in ("phi", "R", "theta") for i in range(3)]
    names += [f"eq.tension[{k + 1}]" for k in range(n)] + [f"eq.tension_b[{k + 1}]" for k in range(n)]
    names += [f"eq.deflection[{k + 1}]" for k in range(n)]
    names += [f"eq.cable[{k + 1}].node[{j + 1}].x[{i + 1}]" for k in range(n) for j in range(counts[k])
              for i in range(3)]
    return names


def assert_equilibrium_and_matrices(path, case, start_values=None):
    """The FMU's calculated parameters are the library's (equilibrium.solve, linear.linearize)."""
    from cablestation.equilibrium import deflections

    st = Station(case)
    e, lm = st.equilibrium, st.linear
    dim = lm.M.shape[0]
    names = equilibrium_names(case)
    got = initialized_values(path, names + matrix_names("M", dim) + matrix_names("C", dim)
                             + matrix_names("K", dim), start_values)
    eq, mats = got[:len(names)], got[len(names):].reshape(3, dim, dim)
    n, L, T = case.N, e.separation, np.abs(e.tensions).max()
    groups = (("angles", np.r_[eq[0:3], eq[6:9]], np.r_[e.p[0:3], e.p[6:9]], 1.0),
              ("R", eq[3:6], e.p[3:6], L),
              ("tensions at both ends", eq[9:9 + 2 * n], np.r_[e.tensions, e.tensions_b], T),
              ("deflections", eq[9 + 2 * n:9 + 3 * n], deflections(case, e), L),
              ("nodes", eq[9 + 3 * n:], np.ravel(e.nodes), L))
    for label, a, b, scale in groups:
        assert np.abs(a - b).max() <= 1e-9 * scale, (label, np.abs(a - b).max() / scale)
    for got_m, want_m, label in zip(mats, (lm.M, lm.C, lm.K), "MCK", strict=True):
        size = max(np.abs(want_m).max(), 1e-300)
        assert np.abs(got_m - want_m).max() <= 1e-8 * size, label


# ---------------------------------------------------------------- the model description
def test_the_heavy_fmu_declares_the_nodes_states_and_the_cables_segments(heavy_fmu):
    md = fmpy.read_model_description(str(heavy_fmu))
    nodes = 4 * 3
    assert md.numberOfEventIndicators == 4 * 4              # one gap per segment
    states = [v.name for v in md.modelVariables if v.name.startswith("state.")]
    assert len(states) == 20 + 6 * nodes
    assert "state.cable[4].node[3].v[3]" in states
    assert len(md.derivatives) == 20 + 6 * nodes
    names = {v.name: v for v in md.modelVariables}
    for k in range(1, 5):
        assert names[f"cable[{k}].mass"].causality == "parameter" and names[f"cable[{k}].mass"].unit == "kg"
        assert names[f"tension_b[{k}]"].causality == "output"
        assert names[f"cable[{k}].deflection"].causality == "output"
    dim = 9 + 3 * nodes
    M = names[f"M[{dim},{dim}]"]
    assert (M.causality, M.variability, M.initial) == ("local", "fixed", "calculated")
    assert f"M[{dim + 1},{dim + 1}]" not in names
    initial = {u.variable.name for u in md.initialUnknowns}
    assert "eq.tension_b[1]" in initial and "state.cable[1].node[1].x[1]" in initial and "M[1,1]" not in initial
    assert "4, 4, 4, 4 segments" in md.description


# ---------------------------------------------------------------- calculated parameters
@pytest.mark.parametrize("which", ["fig3", "mixed"])
def test_the_heavy_fmus_equilibrium_and_M_C_K_are_the_librarys(which, request):
    path = request.getfixturevalue("heavy_fmu" if which == "fig3" else "mixed_fmu")
    assert_equilibrium_and_matrices(path, HEAVY if which == "fig3" else MIXED)


def test_the_cable_masses_are_parameters_lumped_at_initialisation(heavy_fmu):
    mass = np.array([400.0, 200.0, 150.0, 200.0])
    assert_equilibrium_and_matrices(heavy_fmu, heavy(FIG3, mass, 4),
                                    {f"cable[{k + 1}].mass": float(mass[k]) for k in range(4)} | {"dq0[1]": 0.0})


def test_bad_cable_masses_are_refused_naming_the_field(heavy_fmu):
    for value, words in ((0.0, "cable[2].mass: must be > 0: the FMU was built with 4 segments"),
                         (-3.0, "cable[2].mass: must be"), (float("nan"), "fmi2SetReal: cable[2].mass = nan")):
        out = run("bad", heavy_fmu, {"start_values": {"cable[2].mass": value}})
        log = " | ".join(out["log"])
        assert "failed with status 3 (error)" in out["status"], (out["status"], log)
        assert words in log, log


# ---------------------------------------------------------------- runs against the library
OUT = ["separation", "q[1]", "q[5]", "q[8]", "tension[1]", "tension_b[1]", "tension[3]", "tension_b[3]",
       "cable[1].deflection", "cable[3].deflection", "energy", "H[3]"]


def library_columns(r):
    return {"separation": r.separation, "q[1]": r.q[:, 0], "q[5]": r.q[:, 4], "q[8]": r.q[:, 7],
            "tension[1]": r.tensions[:, 0], "tension_b[1]": r.tensions_b[:, 0], "tension[3]": r.tensions[:, 2],
            "tension_b[3]": r.tensions_b[:, 2], "cable[1].deflection": r.deflection[:, 0],
            "cable[3].deflection": r.deflection[:, 2]}


def assert_follows(res, r):
    """Each output within its bound of its size over the run from the library's: 1e-10 for the
    motion (measured up to 1.3e-11, a deflection of the mixed design) and 1e-9 for the tensions
    (3.3e-11: a segment's tension k_s (L - l0) magnifies a length's rounding by 1/strain)."""
    lib = library_columns(r)
    for name in lib:
        size = max(np.abs(lib[name]).max(), 1e-300)
        err = np.abs(res[name] - lib[name]).max() / size
        assert err <= (1e-9 if name.startswith("tension") else 1e-10), (name, err)


def test_the_heavy_fmu_equals_the_library_after_a_kick(heavy_fmu):
    res = fmpy.simulate_fmu(str(heavy_fmu), stop_time=20.0, step_size=0.1, output_interval=0.1, output=OUT)
    r = Station(HEAVY).simulate("case1", t_end=20.0, dt=0.1)
    assert len(res["time"]) == len(r.t)
    assert_follows(res, r)
    E, H = res["energy"], res["H[3]"]            # undamped: both held
    assert np.abs(E - E[0]).max() <= 1e-9 * np.abs(E).max()
    assert np.abs(H - H[0]).max() <= 1e-9 * np.abs(H).max()


def test_model_exchange_with_cvode_follows_the_co_simulation(heavy_fmu):
    cs = fmpy.simulate_fmu(str(heavy_fmu), stop_time=10.0, step_size=0.1, output_interval=0.1, output=OUT)
    me = fmpy.simulate_fmu(str(heavy_fmu), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10,
                           stop_time=10.0, output_interval=0.1, output=OUT)
    assert len(me["time"]) == len(cs["time"])
    for name in ("separation", "q[1]", "q[8]"):
        assert np.abs(me[name] - cs[name]).max() <= 1e-6, name
    for name in ("tension[1]", "tension_b[1]"):
        assert np.abs(me[name] - cs[name]).max() <= 1e-6 * np.abs(cs[name]).max(), name


def test_a_mixed_design_runs_as_the_library_does(mixed_fmu):
    start = {"dq0[4]": 0.02, "dqdot0[2]": 1e-3, "dqdot0[9]": -2e-3}
    res = fmpy.simulate_fmu(str(mixed_fmu), stop_time=20.0, step_size=0.1, output_interval=0.1, start_values=start,
                            output=["separation", "q[1]", "q[5]", "q[8]", "tension[1]", "tension_b[1]", "tension[3]",
                                    "tension_b[3]", "cable[1].deflection", "cable[3].deflection"])
    q0 = np.zeros(9)
    q0[3] = 0.02
    qd = np.zeros(9)
    qd[1], qd[8] = 1e-3, -2e-3
    r = Station(MIXED).simulate(Scenario(dq=q0, rates=qd), t_end=20.0, dt=0.1)
    assert_follows(res, r)


def test_a_winch_and_a_cut_through_the_heavy_fmu_follow_the_library(heavy_fmu):
    names = ["separation", "q[1]", "q[8]", "tension[2]", "tension[1]", "H[1]", "H[2]", "H[3]", "energy",
             "winch_power"]
    events = [[0.0, {"winch[2].rate": 0.01}], [10.0, {"cable[1].cut": True}]]
    out = run("inputs", heavy_fmu, {"h": 0.1, "stop": 16.0, "events": events, "outputs": names,
                                    "booleans": ["cable[1].cut"]})
    rows = np.array(out["rows"])
    cols = {n: rows[:, j] for j, n in enumerate(names)}
    sc = HEAVY.scenario("case1")
    l0 = HEAVY.l0[1]
    lib = Scenario(dq=sc.dq, rates=sc.rates, separation=sc.separation, winch=[Winch(2, [0.0, 16.0], [l0, l0 + 0.16])],
                   cut=[Cut(1, 10.0)])
    r = Station(HEAVY).simulate(lib, t=np.linspace(0.0, 16.0, 161))
    before = slice(0, 101)
    for name, ref in (("separation", r.separation), ("q[1]", r.q[:, 0]), ("tension[2]", r.tensions[:, 1])):
        size = np.abs(ref).max()
        assert np.abs(cols[name][before] - ref[before]).max() <= 1e-9 * size, name
    # after the cut the loose chain's slack segments make the motion chaotic (docs/cables.md):
    # follow it for a second, then hold the invariants
    soon = slice(101, 111)
    assert np.abs(cols["separation"][soon] - r.separation[soon]).max() <= 1e-6
    assert (cols["tension[1]"][101:] == 0).all() and (cols["tension[1]"][:100] > 0).all()
    H = np.column_stack([cols["H[1]"], cols["H[2]"], cols["H[3]"]])
    assert np.abs(H[101:] - H[101]).max() <= 1e-9 * np.linalg.norm(H[101])     # undamped, no torque: H held
    assert out["booleans"] == [True]


def test_the_linear_mode_with_nodes_is_the_librarys_linear_response(heavy_fmu):
    from cablestation import responses

    res = fmpy.simulate_fmu(str(heavy_fmu), stop_time=20.0, step_size=0.1, output_interval=0.1,
                            start_values={"linear": True}, output=["separation", "q[1]", "q[8]", "tension[1]",
                                                                   "tension_b[1]", "cable[1].deflection"])
    st = Station(HEAVY)
    q0, qd0 = st.initial_conditions("case1")
    lm = st.linear
    t = np.linspace(0.0, 20.0, 201)
    assert len(q0) == lm.M.shape[0] and not np.any(q0[9:]) and not np.any(qd0[9:])   # the nodes at rest there
    r = responses.simulate_linear(lm, q0, qd0, t)
    for name, ref in (("q[1]", r.q[:, 0]), ("q[8]", r.q[:, 7]), ("tension[1]", r.tensions[:, 0]),
                      ("tension_b[1]", r.tensions_b[:, 0]), ("cable[1].deflection", r.deflection[:, 0])):
        assert np.abs(res[name] - ref).max() <= 1e-9 * np.abs(ref).max(), name


# ---------------------------------------------------------------- hosts with no Python
@pytest.fixture(scope="session")
def no_python():
    reason = nopython.why_not()
    if reason:
        pytest.skip(f"cannot hide Python here: {reason}")


def test_fmucheck_cs_and_me_run_the_heavy_fmu_with_every_python_hidden(heavy_fmu, no_python, tmp_path):
    if not hosts.FMUCHECK.is_file():
        pytest.skip(f"fmuCheck is not at {hosts.FMUCHECK}")
    # fmuCheck's Model Exchange is forward Euler: its step must resolve the chains' axial modes
    for kind, step, stop in (("cs", 0.1, 10.0), ("me", 2e-5, 0.5)):
        out, log = tmp_path / f"{kind}.csv", tmp_path / f"{kind}.log"
        proc = nopython.run([hosts.FMUCHECK, "-k", kind, "-s", repr(stop), "-h", repr(step), "-l", "3", "-o", out,
                             "-e", log, heavy_fmu], cwd=tmp_path)
        text = log.read_text() if log.exists() else ""
        assert proc.returncode == 0, f"{kind}: {hosts.describe(proc)}\n{text[-3000:]}"
        assert "0 warning(s) and error(s)" in text and "\t0 Error(s)" in text, text[-3000:]
        assert hosts.read_csv(out)["time"][-1] == pytest.approx(stop), kind
    cols = hosts.read_csv(tmp_path / "cs.csv")
    r = Station(HEAVY).simulate("case1", t_end=10.0, dt=0.1)
    assert np.abs(cols["separation"] - np.interp(cols["time"], r.t, r.separation)).max() <= 1e-9
    me = hosts.read_csv(tmp_path / "me.csv")
    # at the library's 0, 0.1, ... 0.5 s from fmuCheck's output every ~1 ms (interpolation error ~3e-9 m);
    # forward Euler's global error is first order in its step (2e-5 s over 0.5 s)
    sep = np.interp(r.t[:6], me["time"], me["separation"])
    assert np.abs(sep - r.separation[:6]).max() <= 1e-5


def test_omsimulator_runs_the_heavy_fmu_with_every_python_hidden(heavy_fmu, no_python, tmp_path):
    exe = hosts.unpack_omsimulator(tmp_path / "oms")
    if exe is None:
        pytest.skip(f"OMSimulator's archive is not at {hosts.OMS_ARCHIVE}")
    proc = nopython.run([exe, heavy_fmu, "--mode=cs", "--stopTime=10", "--stepSize=0.1", "--resultFile=out.mat"],
                        cwd=tmp_path)
    assert proc.returncode == 0, hosts.describe(proc)
    assert "error" not in (proc.stdout + proc.stderr).lower(), hosts.describe(proc)
    cols = hosts.read_oms_mat(tmp_path / "out.mat")
    r = Station(HEAVY).simulate("case1", t_end=10.0, dt=0.1)
    assert np.abs(cols["separation"] - np.interp(cols["time"], r.t, r.separation)).max() <= 1e-9
    assert np.abs(cols["tension_b[1]"] - np.interp(cols["time"], r.t, r.tensions_b[:, 0])).max() <= (
        1e-9 * np.abs(r.tensions_b[:, 0]).max())


def test_the_heavy_win64_dll_runs_under_wine_with_the_linux_digits(heavy_fmu, tmp_path):
    unzipped = tmp_path / "fmu"
    zipfile.ZipFile(heavy_fmu).extractall(unzipped)
    dll = unzipped / "binaries" / "win64" / "CableStation.dll"
    mingw, wine = shutil.which("x86_64-w64-mingw32-gcc"), shutil.which("wine") or shutil.which("wine64")
    if not dll.is_file():
        pytest.skip("the FMU carries no win64 binary (the build had no MinGW-w64)")
    if not mingw or not wine:
        pytest.skip("no x86_64-w64-mingw32-gcc or wine to run the win64 binary")
    cc = shutil.which("cc")
    exe_linux, exe_win = tmp_path / "run_cs", tmp_path / "run_cs.exe"
    subprocess.run([cc, "-O1", "-o", exe_linux, NATIVE_DIR / "run_cs.c", "-ldl"], check=True)
    subprocess.run([mingw, "-O1", "-o", exe_win, NATIVE_DIR / "run_cs.c", "-static"], check=True)
    md = fmpy.read_model_description(str(heavy_fmu))
    by_name = {v.name: v.valueReference for v in md.modelVariables}
    outs = ",".join(str(by_name[n]) for n in ("separation", "tension_b[1]", "cable[2].deflection", "q[8]"))
    uri = (unzipped / "resources").as_uri()
    linux = subprocess.run([exe_linux, unzipped / "binaries" / "linux64" / "CableStation.so", md.guid, uri, "5",
                            "0.1", outs], capture_output=True, text=True, timeout=300)
    assert linux.returncode == 0, hosts.describe(linux)
    shutil.copy(dll, tmp_path / "CableStation.dll")
    env = {"WINEDEBUG": "-all", "PATH": "/usr/bin:/bin", "WINEPREFIX": str(tmp_path / "wineprefix"),
           "HOME": str(tmp_path)}
    win = subprocess.run([wine, exe_win, "CableStation.dll", md.guid, uri, "5", "0.1", outs], capture_output=True,
                         text=True, timeout=600, cwd=tmp_path, env=env)
    assert win.returncode == 0, hosts.describe(win)
    a = np.array([[float(x) for x in ln.split()] for ln in linux.stdout.splitlines()])
    b = np.array([[float(x) for x in ln.split()] for ln in win.stdout.replace("\r", "").splitlines()])
    assert a.shape == b.shape == (51, 5)
    assert np.abs(a - b).max() <= 1e-12 * np.abs(a).max()


# ---------------------------------------------------------------- sweeps through the FMU
def test_a_heavy_sweep_through_the_fmu_on_a_local_cluster_equals_the_library_engine(tmp_path):
    """The FMU engine builds one FMU from the sweep's base case (4 segments a cable) and sets each
    point's cable masses as its parameters, on a real dask LocalCluster; its rows (the FMU's
    equilibrium and the modes of its M, C, K with the nodes) equal the library engine's."""
    pytest.importorskip("dask.distributed")
    pq = pytest.importorskip("pyarrow.parquet")
    from dask.distributed import LocalCluster

    from cablestation import sweep
    from cablestation.fmu import native

    if native.missing():
        pytest.skip(f"the native FMU cannot be built here: {native.missing()}")
    example = Path(__file__).parents[1] / "examples" / "fig3_heavy.toml"
    case_file = tmp_path / "fig3_heavy4.toml"
    case_file.write_text(example.read_text().replace("segments = 10", "segments = 4"))
    spec = tmp_path / "sweep.toml"
    spec.write_text(f'case = "{case_file}"\n[units]\nmass = "lb"\n[grid]\n'
                    '"cable[*].mass" = { values = [100.0, 400.0] }\n')
    s = sweep.load_sweep(spec)
    rows = {}
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0") as c:
        for engine in ("fmu", "library"):
            sweep.run(s, tmp_path / f"{engine}.parquet", engine=engine, scheduler=c.scheduler_address, quiet=True)
            rows[engine] = pq.read_table(tmp_path / f"{engine}.parquet").to_pylist()
    assert len(rows["fmu"]) == len(rows["library"]) == 2
    for a, b in zip(rows["fmu"], rows["library"], strict=True):
        assert a["error"] is None and b["error"] is None, (a["error"], b["error"])
        assert a["separation"] == pytest.approx(b["separation"], rel=1e-12)
        assert a["tension_min"] == pytest.approx(b["tension_min"], rel=1e-10)
        assert a["tension_max"] == pytest.approx(b["tension_max"], rel=1e-10)
        assert a["freq_max"] == pytest.approx(b["freq_max"], rel=1e-10)
        assert abs(a["freq_min"] - b["freq_min"]) <= 1e-10 * b["freq_max"]
    assert rows["fmu"][1]["tension_max"] > rows["fmu"][0]["tension_max"]     # the heavier cables pull harder
