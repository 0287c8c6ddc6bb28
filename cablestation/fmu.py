"""Build the CableStation FMU for a case (pythonfmu) and run it (fmpy).

The FMU carries a copy of the numeric core (numpy and scipy only) under a name unique to the
build, with the slave module renamed likewise: pythonfmu imports the slave by module name,
so two different CableStation FMUs in one process must not share names, and the FMU must not
pick up a different ``cablestation`` that the host happens to have.
"""

import hashlib
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np

from . import equilibrium as eqm
from . import simulate
from .caseio import load_case

CORE_MODULES = ("__init__", "errors", "case", "rotations", "cables", "nonlinear", "equilibrium", "linear",
                "coords", "simulate")
SLAVE_SOURCE = Path(__file__).resolve().parent.parent / "fmu_src" / "cablestation_fmu.py"
DEFAULT_RTOL = 1e-10


def case_data(case, scenario=None, rtol=DEFAULT_RTOL):
    """The FMU's start values (SI) for ``case``; dq0, dqdot0 from ``scenario`` (default: none, zeros)."""
    e = eqm.solve(case)
    if scenario is not None:
        q0, qdot0 = simulate.initial_q(e, case.scenario(scenario))
    else:
        q0, qdot0 = np.zeros(9), np.zeros(9)
    return {"name": case.name, "Omega": case.Omega, "tension_only": bool(case.tension_only),
            "body1.mass": case.body1.mass, "body1.inertia": np.asarray(case.body1.inertia).tolist(),
            "body2.mass": case.body2.mass, "body2.inertia": np.asarray(case.body2.inertia).tolist(),
            "a": case.a.tolist(), "b": case.b.tolist(), "AE": case.AE.tolist(), "l0": case.l0.tolist(),
            "damping": case.damping.tolist(), "dq0": q0.tolist(), "dqdot0": qdot0.tolist(), "rtol": rtol}


def build(case="fig3", out="dist/CableStation.fmu", scenario="default", rtol=DEFAULT_RTOL):
    """Build CableStation.fmu for ``case`` (bundled name, path or Case); returns the FMU's path.

    ``scenario`` sets the start values of dq0, dqdot0: a scenario name, ``"default"`` (the
    case's first scenario, or zeros if it has none) or None (zeros).
    """
    from pythonfmu import FmuBuilder

    case = load_case(case) if isinstance(case, (str, Path)) else case
    if scenario == "default":
        scenario = next(iter(case.scenarios), None)
    data = case_data(case, scenario, rtol)
    core_dir = Path(__file__).resolve().parent
    sources = [(core_dir / f"{m}.py").read_text() for m in CORE_MODULES]
    tag = hashlib.sha1(json.dumps(data, sort_keys=True).encode()
                       + SLAVE_SOURCE.read_bytes() + "".join(sources).encode()).hexdigest()[:12]
    module, core = f"cablestation_fmu_{tag}", f"cablestation_core_{tag}"
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="cablestation_fmu_") as tmp:
        stage = Path(tmp)
        (stage / core).mkdir()
        for name, text in zip(CORE_MODULES, sources, strict=True):
            (stage / core / f"{name}.py").write_text(text)
        slave = SLAVE_SOURCE.read_text().replace('CORE_PACKAGE = "cablestation"', f'CORE_PACKAGE = "{core}"')
        script = stage / f"{module}.py"
        script.write_text(slave)
        (stage / "case.json").write_text(json.dumps(data, indent=1))
        built = FmuBuilder.build_FMU(script, dest=out, project_files=[stage / core, stage / "case.json"],
                                     canGetAndSetFMUstate=True, canSerializeFMUstate=True)
    if Path(built).resolve() != out.resolve():
        shutil.move(built, out)
    return out


def run(path, stop_time=300.0, step=0.1, outputs=None, start_values=None, input=None, start_time=0.0):
    """Run the FMU with fmpy's co-simulation master; returns (result, log messages).

    fmpy stops quietly when a step is discarded; this raises SimulationError (with the FMU's
    log) unless the run reached ``stop_time``. A failed initialisation raises it as well.
    """
    from fmpy import simulate_fmu
    from fmpy.fmi1 import FMICallException

    from .errors import SimulationError

    log = []

    def logger(env, instance, status, category, message):
        log.append((int(status), _text(category), _text(message)))

    try:
        result = simulate_fmu(str(path), start_time=start_time, stop_time=stop_time, step_size=step,
                              output_interval=step, output=outputs, start_values=start_values or {},
                              input=input, logger=logger, debug_logging=True)
    except FMICallException as exc:
        raise SimulationError(f"{exc}; FMU log: " + " | ".join(m for _, _, m in log)) from None
    end = float(result["time"][-1])
    if end < stop_time - 1e-9 * max(1.0, abs(stop_time)):
        raise SimulationError(f"the FMU stopped at t = {end} s before {stop_time} s; FMU log: "
                              + " | ".join(m for _, _, m in log))
    return result, log


def _text(b):
    return b.decode("utf-8", "replace") if isinstance(b, bytes) else str(b)
