"""The CableStation FMU: build it for a case, and run it with fmpy.

Two engines build the same FMU (the same variables, from :mod:`.variables`):

- **native** (:mod:`.native`, the default): the compiled core (:mod:`cablestation.core`),
  emitted as machine code by llvmlite and linked with the C FMI 2.0 layer
  (fmu_src/native/fmi2.c) into ``binaries/linux64/CableStation.so`` and, where the MinGW-w64
  cross compilers are installed, ``binaries/win64/CableStation.dll``. Co-Simulation and Model
  Exchange; the FMU needs nothing installed at the target.
- **python** (:mod:`.python_slave`, the fallback where numba or a C/C++ compiler is missing at
  build time): a pythonfmu slave that needs Python with numpy and scipy at the target.

:func:`engine` tells which one an FMU file carries.
"""

import warnings
from pathlib import Path
from xml.etree import ElementTree

import numpy as np

from .. import responses
from ..api import Station
from ..caseio import load_case
from ..defaults import DT, RTOL, T_END
from ..errors import CaseError, FmuBuildError, FmuBuildWarning, InputError

DEFAULT_RTOL = RTOL
ENGINES = ("native", "python")
__all__ = ["ENGINES", "FmuBuildError", "FmuBuildWarning", "build", "case_data", "engine", "run", "write_reference"]


def case_data(case, scenario=None, rtol=DEFAULT_RTOL):
    """The FMU's start values (SI) for ``case``; dq0, dqdot0 from ``scenario`` (default: none, zeros).
    The bodies and attachments are the declared ones (the FMU lumps the cables' end halves into
    them at initialisation, as the case does at load; docs/cables.md); ``segments`` is each
    cable's segment count, structural (1 for a massless cable)."""
    q0, qdot0 = Station(case).initial_conditions(scenario) if scenario is not None else (np.zeros(9), np.zeros(9))
    q0, qdot0 = q0[:9], qdot0[:9]          # the nodes start at equilibrium, at rest (docs/cables.md)
    orbit = case.orbit_for(case.scenario(scenario) if isinstance(scenario, str) else scenario)
    d = case.declared
    body1, body2, a, b = (d.body1, d.body2, d.a, d.b) if d is not None else (case.body1, case.body2, case.a, case.b)
    mass = np.asarray(case.cable_mass, float)
    return {"name": case.name, "orbit": [orbit.rate, orbit.tilt, orbit.anomaly] if orbit else [0.0, 0.0, 0.0],
            "Omega": case.Omega, "tension_only": bool(case.tension_only),
            "body1.mass": body1.mass, "body1.inertia": np.asarray(body1.inertia).tolist(),
            "body2.mass": body2.mass, "body2.inertia": np.asarray(body2.inertia).tolist(),
            "a": np.asarray(a).tolist(), "b": np.asarray(b).tolist(), "AE": case.AE.tolist(),
            "l0": case.l0.tolist(), "damping": case.damping.tolist(), "cable_mass": mass.tolist(),
            "segments": [int(M) if m > 0 else 1 for m, M in zip(mass, case.segments, strict=True)],
            "dq0": q0.tolist(), "dqdot0": qdot0.tolist(), "rtol": rtol}


def build(case="fig3", out="dist/CableStation.fmu", scenario="default", rtol=DEFAULT_RTOL, with_reference=False,
          engine=None):
    """Build CableStation.fmu for ``case`` (bundled name, path or Case); returns the FMU's path.

    ``scenario`` sets the start values of dq0, dqdot0 and the default experiment's stop time: a
    scenario name, ``"default"`` (the case's first scenario, or zeros if it has none) or None
    (zeros). ``with_reference`` also writes the cross-check files of :func:`write_reference` for
    that scenario. ``engine``: "native", "python", or None for native where it can be built, else
    the Python slave with an FmuBuildWarning that says why.
    """
    from . import native, python_slave

    case = load_case(case) if isinstance(case, (str, Path)) else case
    if scenario == "default":
        scenario = next(iter(case.scenarios), None)
    if engine not in (None, *ENGINES):
        raise InputError(f"engine: expected one of {ENGINES} or None, got {engine!r}")
    data = case_data(case, scenario, rtol)
    out = Path(out)
    if out.suffix != ".fmu":
        raise FmuBuildError(f"{out}: the FMU's file name must end in .fmu")
    out.parent.mkdir(parents=True, exist_ok=True)
    heavy = any(M > 1 for M in data["segments"])
    if engine is None:
        missing = native.missing()
        if missing and heavy:
            raise FmuBuildError(f"case {case.name}: its cables have mass (docs/cables.md), which only the native FMU "
                                f"carries, and the native FMU cannot be built here: {missing}")
        engine = "python" if missing else "native"
        if missing:
            warnings.warn(f"the native FMU cannot be built here ({missing}): built the Python-slave FMU, which "
                          "needs Python with numpy and scipy at the target", FmuBuildWarning, stacklevel=2)
    if engine == "python" and heavy:
        raise InputError(f"engine: the Python-slave FMU carries no cable nodes, and case {case.name}'s cables have "
                         "mass in segments (docs/cables.md); build the native FMU (engine='native')")
    if engine == "native":
        t_end = case.scenario(scenario).t_end if scenario is not None else T_END
        native.build(case, data, out, stop_time=t_end, step=DT)
    else:
        python_slave.build(data, out)
    if with_reference:
        if scenario is None:
            raise CaseError(["--with-reference: the case has no scenario to take initial conditions from"])
        write_reference(out, case, scenario, rtol=rtol)
    return out


def cold_build_notice():
    """A line for the user if the next native build compiles the model from scratch (minutes,
    once per machine and core version), else None."""
    from . import native

    if native.missing() or native.ir_path().is_file():
        return None
    return ("compiling the model for the native FMU (once per machine and version, a few minutes; later builds "
            "take a second) ...")


def describe(path):
    """What the FMU at ``path`` carries, in words."""
    import zipfile

    names = zipfile.ZipFile(path).namelist()
    platforms = sorted(n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") == 2)
    kind = ("native: needs nothing at the target" if engine(path) == "native"
            else "Python slave: needs Python with numpy and scipy at the target")
    return f"{kind}; binaries for {', '.join(platforms)}"


def engine(path):
    """Which engine built the FMU at ``path``: "native" or "python"."""
    import zipfile

    with zipfile.ZipFile(path) as z:
        tool = ElementTree.fromstring(z.read("modelDescription.xml")).get("generationTool", "")
    return "native" if tool.startswith("cablestation native") else "python"
REFERENCE_OUTPUTS = ("separation", "q[1]", "q[2]", "q[3]", "q[4]", "q[7]", "q[8]", "q[9]", "omega1[3]", "tension[1]")


def reference_input(t):
    """The torque history of the reference files: slow sinusoids about body x [N m], (n, 6)."""
    u = np.zeros((len(t), 6))
    u[:, 0] = 20.0 * np.sin(2 * np.pi * t / 60.0)
    u[:, 3] = -10.0 * np.cos(2 * np.pi * t / 45.0)
    return u


def write_reference(fmu_path, case="fig3", scenario="case1", stop_time=T_END, step=DT, rtol=DEFAULT_RTOL):
    """Files for a compliance or cross-check run, in the FMI cross-check layout, beside the FMU:
    <Model>_ref.csv (from the library, not the FMU), <Model>_in.csv, <Model>_ref.opt, ReadMe.txt.

    The FMU's start values must be the scenario's (``build(..., scenario=scenario)``).
    """
    station = Station(case)
    fmu_path = Path(fmu_path)
    model_name = fmu_path.stem
    t = responses.time_grid(stop_time, step)
    u = reference_input(t)
    r = station.simulate(scenario, t=t, rtol=rtol, torques=u)
    columns = {"separation": r.separation, "omega1[3]": r.omega1[:, 2], "tension[1]": r.tensions[:, 0]}
    columns.update({f"q[{i + 1}]": r.q[:, i] for i in range(9)})
    folder = fmu_path.parent
    _write_csv(folder / f"{model_name}_ref.csv", t, {k: columns[k] for k in REFERENCE_OUTPUTS})
    # every input of the FMU, so that a host replaying the file sets them all (the winches at
    # rest and no cut: the reference run has neither)
    inputs = {f"T{b}[{i}]": u[:, 3 * (b - 1) + i - 1] for b in (1, 2) for i in (1, 2, 3)}
    inputs |= {f"winch[{k + 1}].rate": np.zeros(len(t)) for k in range(station.case.N)}
    inputs |= {f"cable[{k + 1}].cut": np.zeros(len(t)) for k in range(station.case.N)}
    _write_csv(folder / f"{model_name}_in.csv", t, inputs)
    (folder / f"{model_name}_ref.opt").write_text(
        f"StartTime,0.0\nStopTime,{stop_time!r}\nStepSize,{step!r}\nRelTol,{rtol!r}\n")
    (folder / "ReadMe.txt").write_text(
        f"{model_name}.fmu: case {station.case.name}, scenario {scenario}, nonlinear mode (FMI 2.0 co-simulation).\n"
        f"{model_name}_ref.csv: reference outputs computed by the cablestation library (not by the FMU)\n"
        f"  with DOP853 at rtol {rtol}, inputs held constant over each communication step.\n"
        f"{model_name}_in.csv: the torque inputs T1[1..3], T2[1..3] [N m] at each communication point, and the\n"
        "  winch rates winch[k].rate [m/s] and cuts cable[k].cut (0: none), which the reference run does not use.\n"
        f"{model_name}_ref.opt: start time, stop time, communication step, relative tolerance.\n"
        "Check: simulate the FMU with these inputs and options, then compare with\n"
        "fmpy.util.validate_result(result, reference) (0 means no outliers).\n")
    return [folder / f"{model_name}{s}" for s in ("_ref.csv", "_in.csv", "_ref.opt")] + [folder / "ReadMe.txt"]


def _write_csv(path, t, columns):
    names = ["time", *columns]
    data = np.column_stack([t, *columns.values()])
    with open(path, "w") as f:
        f.write(",".join(f'"{n}"' for n in names) + "\n")
        for row in data:
            f.write(",".join(repr(float(v)) for v in row) + "\n")


def run(path, stop_time=T_END, step=DT, outputs=None, start_values=None, input=None, start_time=0.0):
    """Run the FMU with fmpy's co-simulation master; returns (result, log messages).

    fmpy stops quietly when a step is discarded; this raises SimulationError (with the FMU's
    log) unless the run reached ``stop_time``. A failed initialisation raises it as well.
    """
    from fmpy import simulate_fmu
    from fmpy.fmi1 import FMICallException

    from ..errors import SimulationError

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
