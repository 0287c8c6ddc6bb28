"""Runs one FMU scenario in its own process and prints its result as one JSON line.

    python tests/fmu_runner.py SCENARIO FMU_PATH [JSON_ARGS]

The FMU tests call this in a fresh process, as a user's script would run the FMU, and check
that the process ends normally (exit status 0, the interpreter's own clean-up included).
It needs only fmpy and numpy, not cablestation.
"""

import json
import shutil
import sys
import tempfile

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def _open(path, name="instance"):
    from fmpy.fmi1 import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    md = read_model_description(path)
    unzipdir = extract(path, tempfile.mkdtemp(prefix="cs_fmu_"))
    log = []

    def logger(env, instance, status, category, message):
        log.append(message.decode() if isinstance(message, bytes) else str(message))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name)
    fmu.instantiate(loggingOn=True, callbacks=callbacks)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return fmu, vr, log, unzipdir, callbacks


def _close(fmu, unzipdir, terminate=True):
    if terminate:                # not after fmi2Reset: an instantiated FMU is freed, not terminated (FMI 2.0)
        fmu.terminate()
    fmu.freeInstance()
    fmu.freeLibrary()
    shutil.rmtree(unzipdir, ignore_errors=True)


def _init(fmu, vr, start_values=None):
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    for name, value in (start_values or {}).items():
        if isinstance(value, bool):
            fmu.setBoolean([vr[name]], [value])
        else:
            fmu.setReal([vr[name]], [float(value)])
    fmu.exitInitializationMode()


def _run(fmu, vr, names, t0, t1, h):
    refs = [vr[n] for n in names]
    rows = []
    n = int(round((t1 - t0) / h))
    for k in range(n):
        fmu.doStep(currentCommunicationPoint=t0 + k * h, communicationStepSize=h)
        rows.append(fmu.getReal(refs))
    return rows


def simulate(path, args):
    """fmpy.simulate_fmu with the given outputs, start values and (optional) input table."""
    from fmpy import simulate_fmu

    log = []

    def logger(env, instance, status, category, message):
        log.append(message.decode() if isinstance(message, bytes) else str(message))

    inp = None
    if args.get("input"):
        names = ["time"] + args["input_names"]
        inp = np.array([tuple(r) for r in args["input"]], dtype=[(n, float) for n in names])
    try:
        res = simulate_fmu(path, stop_time=args["stop_time"], step_size=args.get("step", 0.1),
                           output_interval=args.get("step", 0.1), output=args["outputs"],
                           start_values=args.get("start_values", {}), input=inp, logger=logger, debug_logging=True,
                           relative_tolerance=args.get("relative_tolerance"))
    except Exception as exc:
        if not args.get("expect_error"):
            raise
        return {"error": str(exc), "log": log}
    return {"columns": {n: res[n] for n in res.dtype.names}, "log": log}


def crosscheck(path, args):
    """Simulate the FMU as a cross-check tool would, from the files beside it, and validate."""
    from pathlib import Path

    from fmpy import simulate_fmu
    from fmpy.util import read_csv, validate_result

    fmu = Path(path)
    opt = dict(line.split(",") for line in (fmu.parent / f"{fmu.stem}_ref.opt").read_text().split())
    reference = read_csv(str(fmu.parent / f"{fmu.stem}_ref.csv"))
    inputs = read_csv(str(fmu.parent / f"{fmu.stem}_in.csv"))
    stop = float(opt["StopTime"])
    import warnings
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = simulate_fmu(path, start_time=float(opt["StartTime"]), stop_time=stop,
                              step_size=float(opt["StepSize"]), output_interval=float(opt["StepSize"]), input=inputs,
                              output=list(reference.dtype.names[1:]))
    deviation = {}
    for name in reference.dtype.names[1:]:
        deviation[name] = float(np.abs(result[name] - reference[name]).max() / np.abs(reference[name]).max())
    return {"rel_out": float(validate_result(result, reference, stop_time=stop)), "end": float(result["time"][-1]),
            "stop": stop, "deviation": deviation, "warnings": [str(w.message) for w in caught]}


def state(path, args):
    """get/set and serialised FMU state reproduce a run bit for bit."""
    names = ["q[1]", "q[4]", "q[9]", "separation", "tension[1]"]
    fmu, vr, log, unzipdir, _ = _open(path)
    _init(fmu, vr, args.get("start_values"))
    _run(fmu, vr, names, 0.0, 20.0, 0.1)
    s = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(s)
    first = _run(fmu, vr, names, 20.0, 40.0, 0.1)
    fmu.setFMUstate(s)
    second = _run(fmu, vr, names, 20.0, 40.0, 0.1)
    s2 = fmu.deSerializeFMUstate(blob)
    fmu.setFMUstate(s2)
    third = _run(fmu, vr, names, 20.0, 40.0, 0.1)
    fmu.freeFMUstate(s)
    fmu.freeFMUstate(s2)
    _close(fmu, unzipdir)
    return {"first": first, "second": second, "third": third, "log": log}


def reset(path, args):
    """A run, fmi2Reset, the same run again."""
    names = ["q[1]", "q[4]", "separation"]
    fmu, vr, log, unzipdir, _ = _open(path)
    runs = []
    for _ in range(2):
        _init(fmu, vr, args.get("start_values"))
        runs.append(_run(fmu, vr, names, 0.0, 10.0, 0.1))
        fmu.reset()
    _close(fmu, unzipdir, terminate=False)
    return {"runs": runs, "log": log}


def two_instances(path, args):
    """Two instances with different parameters stepped alternately in one process."""
    names = ["q[1]", "q[4]", "separation"]
    a = _open(path, "a")
    b = _open(path, "b")
    _init(a[0], a[1], args["a"])
    _init(b[0], b[1], args["b"])
    ra, rb = [], []
    for k in range(100):
        ra += _run(a[0], a[1], names, k * 0.1, (k + 1) * 0.1, 0.1)
        rb += _run(b[0], b[1], names, k * 0.1, (k + 1) * 0.1, 0.1)
    _close(a[0], a[3])
    _close(b[0], b[3])
    alone = {}
    for key in ("a", "b"):
        fmu, vr, _, unzipdir, _ = _open(path, key)
        _init(fmu, vr, args[key])
        alone[key] = _run(fmu, vr, names, 0.0, 10.0, 0.1)
        _close(fmu, unzipdir)
    return {"a": ra, "b": rb, "a_alone": alone["a"], "b_alone": alone["b"]}


def bad(path, args):
    """Initialisation with bad parameters: the status and the log."""
    fmu, vr, log, unzipdir, _ = _open(path)
    status = "ok"
    try:
        _init(fmu, vr, args["start_values"])
    except Exception as exc:
        status = str(exc)
    fmu.freeInstance()
    fmu.freeLibrary()
    shutil.rmtree(unzipdir, ignore_errors=True)
    return {"status": status, "log": log}


def fixed_after_init(path, args):
    """A fixed parameter set after initialisation: the status, the value kept, the log."""
    from fmpy.fmi1 import FMICallException

    fmu, vr, log, unzipdir, _ = _open(path)
    _init(fmu, vr, {})
    before = fmu.getReal([vr[args["name"]]])[0]
    try:
        fmu.setReal([vr[args["name"]]], [args["value"]])
        status = 0
    except FMICallException as exc:
        status = exc.status
    after = fmu.getReal([vr[args["name"]]])[0]
    try:
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
        step = "ok"
    except FMICallException as exc:
        step = str(exc)
    fmu.reset()
    _init(fmu, vr, {})
    fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
    q = fmu.getReal([vr["q[1]"]])
    _close(fmu, unzipdir)
    return {"status": int(status), "before": before, "after": after, "step": step, "q1_after_reset": q, "log": log}


def step_failure(path, args):
    """A torque input that breaks the integration at t = 1: the step's status, where the FMU
    stays, and the run going on once the torque is back to zero, beside a run without it."""
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import fmi2LastSuccessfulTime

    names = ["q[1]", "q[4]", "separation"]
    fmu, vr, log, unzipdir, _ = _open(path, "failing")
    _init(fmu, vr, {})
    _run(fmu, vr, names, 0.0, 1.0, 0.1)
    before = fmu.getReal([vr[n] for n in names])
    fmu.setReal([vr["T1[1]"]], [args["torque"]])
    try:
        fmu.doStep(currentCommunicationPoint=1.0, communicationStepSize=0.1)
        status = 0
    except FMICallException as exc:
        status = exc.status
    after = fmu.getReal([vr[n] for n in names])
    last_time = fmu.getRealStatus(fmi2LastSuccessfulTime)
    fmu.setReal([vr["T1[1]"]], [0.0])
    resumed = _run(fmu, vr, names, 1.0, 2.0, 0.1)
    _close(fmu, unzipdir)
    fmu, vr, _, unzipdir, _ = _open(path, "plain")
    _init(fmu, vr, {})
    plain = _run(fmu, vr, names, 0.0, 2.0, 0.1)[10:]
    _close(fmu, unzipdir)
    return {"status": status, "before": before, "after": after, "last_time": last_time, "resumed": resumed,
            "plain": plain, "log": log}


def inputs(path, args):
    """Step the FMU by hand from 0 with step ``h`` to ``stop``, setting the inputs of ``events``
    ([t, {name: value}], Real or Boolean, in time order) at their communication points, and
    record ``outputs`` at t = 0 and after each step."""
    fmu, vr, log, unzipdir, _ = _open(path)
    _init(fmu, vr, args.get("start_values"))
    refs = [vr[n] for n in args["outputs"]]
    h, n = args["h"], int(round(args["stop"] / args["h"]))
    events = [(int(round(t / h)), values) for t, values in args["events"]]
    rows = [fmu.getReal(refs)]
    for k in range(n):
        for _, values in [ev for ev in events if ev[0] == k]:
            for name, value in values.items():
                if isinstance(value, bool):
                    fmu.setBoolean([vr[name]], [value])
                else:
                    fmu.setReal([vr[name]], [float(value)])
        try:
            fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        except Exception as exc:
            if not args.get("expect_error"):
                raise
            # after fmi2Error an FMU is freed, not terminated (FMI 2.0); after fmi2Discard it may be
            _close(fmu, unzipdir, terminate=getattr(exc, "status", 3) < 3)
            return {"rows": rows, "error": str(exc), "time": k * h, "log": log}
        rows.append(fmu.getReal(refs))
    cut = fmu.getBoolean([vr[name] for name in args.get("booleans", [])])
    _close(fmu, unzipdir)
    return {"rows": rows, "booleans": cut, "log": log}


if __name__ == "__main__":
    scenario, fmu_path = sys.argv[1], sys.argv[2]
    arguments = json.loads(sys.argv[3]) if len(sys.argv) > 3 else {}
    result = globals()[scenario](fmu_path, arguments)
    sys.stdout.write("RESULT " + json.dumps(result, default=lambda o: np.asarray(o).tolist()) + "\n")
