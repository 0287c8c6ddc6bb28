"""The FMU engine of :mod:`cablestation.sweep`: each point through the CableStation FMU with fmpy.

The FMU is built once for the sweep's base case (on the client) and shipped to the workers as
bytes; each worker process writes and extracts it once and keeps one instance, which it resets
and initialises for every point with the point's parameters (the FMU's variable names). A
scenario's winches and cuts are the FMU's inputs ``winch[k].rate`` and ``cable[k].cut``, set at
the schedule's breakpoints, on which the FMU steps exactly.
"""

import dataclasses
import hashlib
from pathlib import Path

import numpy as np

from .. import chains, linear, responses
from .. import equilibrium as eqm
from ..case import Q_NAMES, Q_PHI, Q_R, Q_THETA, Schedule
from ..errors import InputError, SimulationError
from ..rotations import euler123, expm_skew, log_rotation
from .metrics import equilibrium_metrics, response_metrics


def build_fmu(sweep, say):
    """Build the FMU of the sweep's base case once (pythonfmu) and return its bytes."""
    import tempfile

    from .. import fmu
    try:
        import fmpy  # noqa: F401
        import pythonfmu  # noqa: F401
    except ImportError as exc:
        raise InputError(f"engine fmu: needs the fmu extra ({exc.name} is missing): "
                         "pip install 'cablestation[fmu]'") from None
    say("building the FMU ...")
    with tempfile.TemporaryDirectory(prefix="cablestation_sweep_") as tmp:
        path = fmu.build(sweep.case, Path(tmp) / "CableStation.fmu", scenario=None, rtol=sweep.rtol)
        return Path(path).read_bytes()


_INSTANCES = {}
"""This process's FMU instances, one per FMU (its SHA-256) and worker thread: each extracted
once, reset between points. A worker with one thread (as the local cluster's, and as the
docs/sweeps.md starts them) has one instance."""
_DIGESTS = {}
FMI2_FATAL = 4                   # fmi2Status of an instance that must be freed


class FmuInstance:
    """One instance of a CableStation FMU in this process, driven through fmpy's FMU2Slave.

    The FMU is written and extracted once when the instance is made; each point resets the
    instance (fmi2Reset) and initialises it with the point's parameters. A failed
    initialisation is fmi2Error from the native layer, and the instance is reset for the next
    point; only after fmi2Fatal (pythonfmu's binary) is it freed and a new one made from the
    same extracted files. ``extractions``, ``instantiations`` and ``initializations`` count
    what was done.
    """

    def __init__(self, blob):
        import atexit
        import tempfile

        from fmpy import extract, read_model_description

        self.dir = Path(tempfile.mkdtemp(prefix="cablestation_sweep_fmu_"))
        path = self.dir / "CableStation.fmu"
        path.write_bytes(blob)
        self.md = read_model_description(str(path))
        self.unzipdir = extract(str(path), str(self.dir / "extracted"))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log = []
        self.fmu = None
        self.fresh = False
        self.extractions, self.instantiations, self.initializations = 1, 0, 0
        atexit.register(self.close)

    def _instantiate(self):
        from fmpy.fmi1 import calloc, free
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        def logger(env, instance, status, category, message):
            self.log.append(message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message))

        if self.fmu is None:
            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                                 modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="sweep")
        self._callbacks = fmi2CallbackFunctions()       # kept referenced while the instance lives
        self._callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu.instantiate(loggingOn=True, callbacks=self._callbacks)
        self.instantiations += 1
        self.fresh = True

    def initialize(self, values):
        """Reset (or make) the instance and initialise it with ``values`` (parameters and inputs):
        name -> float or bool."""
        if not self.fresh:
            if self.fmu is not None:
                self.fmu.reset()
            else:
                self._instantiate()
        self.fresh = False
        self.initializations += 1
        self.log.clear()
        fmu = self.fmu
        try:
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            self.set_inputs(values)
            fmu.exitInitializationMode()
        except Exception as exc:
            if getattr(exc, "status", None) == FMI2_FATAL:
                # The instance is done for (pythonfmu's binary says fmi2Fatal). fmpy's
                # freeInstance also unloads the library, so the next point needs a new
                # FMU2Slave: the old one's function pointers lead into unmapped memory.
                fmu.freeInstance()
                self.fmu = None
            # fmi2Error (the native layer): the instance stays usable; the next point resets it.
            raise SimulationError(f"FMU initialisation failed ({exc}): " + " | ".join(self.log)) from None

    def get(self, names):
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def set_inputs(self, values):
        """Set variables (parameters in initialisation, inputs): name -> float or bool."""
        reals = {k: v for k, v in values.items() if not isinstance(v, bool)}
        bools = {k: v for k, v in values.items() if isinstance(v, bool)}
        self.fmu.setReal([self.vr[k] for k in reals], [float(v) for v in reals.values()])
        self.fmu.setBoolean([self.vr[k] for k in bools], list(bools.values()))

    def run(self, t, names, inputs=None):
        """Step through the times t (from t[0] = 0), reading ``names`` at each; (len(t), len(names)).
        ``inputs`` maps an index k of t to the inputs (name -> value) set at t[k], before the step
        from there."""
        inputs = inputs or {}
        out = np.empty((len(t), len(names)))
        out[0] = self.get(names)
        for k in range(1, len(t)):
            try:
                if k - 1 in inputs:
                    self.set_inputs(inputs[k - 1])
                self.fmu.doStep(currentCommunicationPoint=t[k - 1], communicationStepSize=t[k] - t[k - 1])
            except Exception as exc:
                self.fresh = False
                raise SimulationError(f"FMU step from t = {t[k - 1]:g} s failed ({exc}): "
                                      + " | ".join(self.log)) from None
            out[k] = self.get(names)
        return out

    def close(self):
        import shutil
        if self.fmu is not None:
            self.fmu.terminate()
            self.fmu.freeInstance()
            self.fmu = None
        shutil.rmtree(self.dir, ignore_errors=True)


def fmu_instance(blob):
    """This thread's instance of the FMU ``blob`` (bytes), made on first use."""
    import threading
    if id(blob) not in _DIGESTS:                 # the same bytes object serves every task of a worker
        _DIGESTS[id(blob)] = (blob, hashlib.sha256(blob).hexdigest())
    key = (_DIGESTS[id(blob)][1], threading.get_ident())
    if key not in _INSTANCES:
        _INSTANCES[key] = FmuInstance(blob)
    return _INSTANCES[key]


def fmu_start_values(case, q0, qdot0, rtol, linear_model=False, orbit=None):
    """The FMU's parameters for ``case`` (SI) on ``orbit`` (None: none), by the FMU's variable
    names (the variable table's)."""
    from ..fmu import case_data, variables

    data = case_data(case, None, rtol) | {"dq0": list(q0), "dqdot0": list(qdot0),
                                         "orbit": [orbit.rate, orbit.tilt, orbit.anomaly] if orbit else [0.0] * 3}
    return variables.start_values(data) | {"linear": bool(linear_model)}


def _inputs(schedule, t):
    """The FMU's winch and cut inputs of ``schedule`` from time t on, by the FMU's variable names."""
    rates, cut = schedule.rates(t), schedule.cut(t)
    return {**{f"winch[{k + 1}].rate": float(rates[k]) for k in range(schedule.N)},
            **{f"cable[{k + 1}].cut": True for k in np.flatnonzero(cut)}}


def _q_about(e, e_from, q):
    """q (n, 9) about equilibrium ``e`` of the attitudes and positions that are q about ``e_from``:
    A = exp(-φ̃') A_e (as :func:`cablestation.coords.state_from_q`)."""
    out = np.empty_like(q)
    for blk, attitude in ((Q_PHI, "A"), (Q_THETA, "B")):
        turn = np.array([expm_skew(-v) for v in q[:, blk]]) @ getattr(e_from, attitude) @ getattr(e, attitude).T
        out[:, blk] = -log_rotation(turn)
    out[:, Q_R] = q[:, Q_R] + np.asarray(e_from.R) - np.asarray(e.R)
    return out


def _equilibrium(inst, N):
    """The equilibrium the initialised FMU computed (its calculated parameters)."""
    p = inst.get([f"eq.{n}[{i}]" for n in ("phi", "R", "theta") for i in (1, 2, 3)])
    tensions = inst.get([f"eq.tension[{k}]" for k in range(1, N + 1)])
    return eqm.EquilibriumPoint(p=p, A=euler123(p[Q_PHI]), B=euler123(p[Q_THETA]), tensions=tensions)


def fmu_point(sweep, values, row, blob):
    """Evaluate one point through the FMU (same columns as :func:`~cablestation.sweep.library_point`).

    The equilibrium, M, C and K are the FMU's calculated parameters; the responses are the
    FMU's nonlinear run and, after a reset, its exact linear run (``linear = true``). A
    scenario with a ``separation`` needs the equilibrium first: the FMU is initialised once
    to read it, then reset and started from the scenario's deviation.

    A winch that starts a cable at another unstretched length than the case's (the FMU starts
    at its parameter ``cable[k].l0``) is run by an FMU initialised with that length: it starts
    at the same state, its q (about the equilibrium at that length) is turned back into q about
    the design's equilibrium.
    """
    case, scenario = sweep.design(values)
    row["spin_limit"] = eqm.centrifugal_limit(case)
    inst = fmu_instance(blob)
    zeros = np.zeros(9)
    schedule = Schedule(scenario, case.l0) if scenario is not None else None
    inputs = {} if scenario is None else {k: v for k, v in _inputs(schedule, 0.0).items() if v}
    q0, qdot0 = (zeros, zeros) if scenario is None else (np.array(scenario.dq), np.array(scenario.rates))
    orbit = case.orbit_for(scenario)
    inst.initialize(fmu_start_values(case, q0, qdot0, sweep.rtol, orbit=orbit) | inputs)
    N = case.N
    e = _equilibrium(inst, N)
    counts = chains.node_counts(case.cable_mass, case.segments)
    dim = 9 + 3 * int(counts.sum())                                      # q with the heavy cables' nodes
    M, C, K = (inst.get([f"{m}[{i},{j}]" for i in range(1, dim + 1) for j in range(1, dim + 1)]).reshape(dim, dim)
               for m in ("M", "C", "K"))
    # B_u does not enter the eigenvalues; the modes are those of the FMU's M, C, K.
    lm = linear.LinearModel(case=case, equilibrium=e, M=M, C=C, K=K, K_d=None, K_c=None, B_u=np.zeros((dim, 6)),
                            B_l=None, G=None, unit=None, q_names=Q_NAMES + linear.node_names(counts))
    row.update(equilibrium_metrics(e, lm.modes()))
    if scenario is None:
        return
    t = responses.time_grid(sweep.t_end or scenario.t_end, sweep.dt)
    q0, qdot0 = responses.initial_q(e, scenario)
    start, e_run, q_run = case, e, q0
    if not np.array_equal(schedule.l0(t[0]), case.l0):
        start = dataclasses.replace(case, l0=schedule.l0(t[0]), scenarios={})
        inst.initialize(fmu_start_values(start, zeros, zeros, sweep.rtol, orbit=orbit))
        e_run = _equilibrium(inst, N)
        q_run = _q_about(e_run, e, q0[None])[0]
    if scenario.separation is not None or e_run is not e:
        inst.initialize(fmu_start_values(start, q_run, qdot0, sweep.rtol, orbit=orbit) | inputs)
    # The FMU steps to every output time and every breakpoint, and takes the inputs there.
    inside = schedule.breakpoints[(schedule.breakpoints > t[0]) & (schedule.breakpoints < t[-1])]
    times = np.union1d(t, inside)
    at = {int(np.searchsorted(times, b)): _inputs(schedule, b) for b in inside}
    qn = [f"q[{i}]" for i in range(1, 10)]
    # on an orbit the conserved quantity is the Jacobi integral (metrics' energy_drift)
    E = "jacobi" if orbit is not None and orbit.rate > 0 else "energy"
    Y = inst.run(times, qn + ["separation", E] + [f"tension[{k}]" for k in range(1, N + 1)], at)
    Y = Y[np.searchsorted(times, t)]
    q = Y[:, :9] if e_run is e else _q_about(e, e_run, Y[:, :9])
    # At a time where an input changes, the outputs are those of the interval that ends there.
    cut = (schedule.cut_times[None, :] < t[:, None]) | (schedule.cut_times[None, :] <= t[0])
    nl = responses.Response(model="nonlinear", t=t, q=q, qdot=None, separation=Y[:, 9], omega1=None,
                            omega2=None, tensions=Y[:, 11:], energy=Y[:, 10], cut=cut)
    li = None
    if sweep.runs_linear:
        inst.initialize(fmu_start_values(case, q0, qdot0, sweep.rtol, linear_model=True))
        X = inst.run(t, qn + ["separation"])
        li = responses.Response(model="linear", t=t, q=X[:, :9], qdot=None, separation=X[:, 9], omega1=None,
                                omega2=None, tensions=None)
    row.update(response_metrics(nl, li, e))
