"""Real FMU hosts, run as their users run them, for tests/test_fmu_hosts.py and tests/stress_hosts.py.

Every host process gets nothing in its environment but the venv's bin folder (and the
system's) on PATH: no LD_PRELOAD, no PYTHONMALLOC, PYTHONPATH or PYTHONHOME. The hosts are
FMUComplianceChecker and OMSimulator from ``../shared/tools/`` (see its README), fmpy in a
fresh Python process (tests/fmu_runner.py), and a small threaded C host (tests/c_host/host.c).
"""

import csv
import json
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
TOOLS = ROOT.parent / "shared" / "tools"
FMUCHECK = TOOLS / "fmucheck" / "fmuCheck.linux64"
OMS_ARCHIVE = TOOLS / "omsimulator" / "omsimulator-linux64.tar.xz"
RUNNER = Path(__file__).with_name("fmu_runner.py")
C_HOST = Path(__file__).with_name("c_host") / "host.c"
CRASH_CODES = {134: "SIGABRT", 139: "SIGSEGV", -6: "SIGABRT", -11: "SIGSEGV"}


def clean_env():
    """The environment of every host process: PATH with the venv first, nothing else."""
    return {"PATH": f"{Path(sys.executable).parent}:/usr/bin:/bin"}


def fmucheck(fmu, workdir, stop=5.0, step=0.1, inputs=None, log_level=4, kind="cs"):
    """Run fmuCheck on ``fmu`` as ``kind`` ("cs" or "me": without -k it runs both, and its CSV
    holds the last); returns (completed process, log text, result CSV path)."""
    workdir = Path(workdir)
    out, log = workdir / "out.csv", workdir / "log.txt"
    cmd = [str(FMUCHECK), "-k", kind, "-s", repr(stop), "-h", repr(step), "-l", str(log_level), "-o", str(out),
           "-e", str(log)]
    if inputs is not None:
        cmd += ["-i", str(inputs)]
    proc = subprocess.run([*cmd, str(fmu)], capture_output=True, text=True, timeout=600, env=clean_env(),
                          cwd=workdir)
    return proc, log.read_text() if log.exists() else "", out


def read_csv(path):
    """A host's result CSV as {column: array}."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return {name: np.array([float(r[j]) for r in rows[1:]]) for j, name in enumerate(rows[0])}


def write_inputs(path, columns):
    """An input file for fmuCheck: {"time": [...], name: [...]} -> CSV with quoted names."""
    names = list(columns)
    with open(path, "w") as f:
        f.write(",".join(f'"{n}"' for n in names) + "\n")
        for row in zip(*columns.values(), strict=True):
            f.write(",".join(repr(float(v)) for v in row) + "\n")
    return path


def unpack_omsimulator(dest):
    """OMSimulator unpacked into ``dest``; returns its executable (None if the archive is absent)."""
    if not OMS_ARCHIVE.is_file():
        return None
    exe = Path(dest) / "bin" / "OMSimulator"
    if not exe.exists():
        with tarfile.open(OMS_ARCHIVE) as tar:
            tar.extractall(dest, filter="tar")
    return exe


def omsimulator(exe, args, workdir):
    """Run OMSimulator with ``args`` (an FMU and options, or a Lua script); the completed process."""
    return subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, timeout=600,
                          env=clean_env(), cwd=workdir)


def omsimulator_lua(exe, workdir, body):
    """Run a Lua script (``body``, with {fmu} filled in by the caller) in OMSimulator."""
    script = Path(workdir) / "script.lua"
    script.write_text(body)
    return omsimulator(exe, [script], workdir)


def read_oms_mat(path):
    """An OMSimulator .mat result (OpenModelica's format, binTrans) as {name: array} over its
    time samples, keeping the last sample at each time (OMSimulator records each step twice)."""
    from scipy.io import loadmat

    m = loadmat(str(path), chars_as_strings=False)
    names = ["".join(c).rstrip() for c in m["name"].T]
    info, data2 = m["dataInfo"], m["data_2"]
    t = data2[0]
    keep = np.r_[np.diff(t) > 0, True]
    columns = {}
    for j, name in enumerate(names):
        if info[0, j] == 2 or name == "time":
            row = abs(int(info[1, j])) - 1
            columns[name] = np.sign(info[1, j]) * data2[row][keep]
    return columns


def fmpy_simulate(fmu, stop, outputs, start_values=None, step=0.1):
    """fmpy.simulate_fmu in a fresh Python process with the clean environment; returns
    (completed process, columns or None)."""
    args = {"stop_time": stop, "step": step, "outputs": outputs, "start_values": start_values or {}}
    proc = subprocess.run([sys.executable, str(RUNNER), "simulate", str(fmu), json.dumps(args)],
                          capture_output=True, text=True, timeout=600, env=clean_env())
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if not lines:
        return proc, None
    return proc, {k: np.array(v) for k, v in json.loads(lines[-1][len("RESULT "):])["columns"].items()}


def compile_c_host(dest):
    """tests/c_host/host.c compiled to ``dest`` (None without a C compiler)."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if not cc:
        return None
    subprocess.run([cc, "-O1", "-o", str(dest), str(C_HOST), "-ldl", "-lpthread"], check=True)
    return Path(dest)


def describe(proc):
    """How a host process ended, for assertion messages."""
    code = proc.returncode
    how = CRASH_CODES.get(code, "")
    return f"exit {code} {how}\nstdout: {proc.stdout[-2000:]}\nstderr: {proc.stderr[-2000:]}"
