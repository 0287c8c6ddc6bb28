"""pythonfmu slave of the CableStation FMU: maps FMI variables to the cablestation core.

No physics lives here. ``cablestation.fmu.build`` copies this file into the FMU under a
unique module name (two FMUs in one process must not share one), with the core it carries
under a unique package name; resources/python.json beside it names that package ("core"),
and resources/case.json holds the case's values as start values (N fixed at build time).

The FMU's native layer (fmu_src/native/cablestation_fmi2.c) calls the methods of pythonfmu's
Fmi2Slave API below. An exception raised here becomes fmi2Error with its message logged;
CableStationError carries a message meant for the user. ``do_step`` returns False (fmi2Discard)
when the integrator fails, staying at the last good communication point.

The native layer also reads and runs parts of the slave without Python, through the arrays
whose addresses ``native_layout`` gives (layouts NAT_* and CTL_* below, the same in the C
source): it serves fmi2GetReal of the motion outputs from the buffer the slave fills (slots
kernel.OUT_*), and, on the compiled path, while the slave allows it (ctl[CTL_FAST]: stepping,
no input changed since the last step, not in linear mode), runs fmi2DoStep as the
propagator's C-callable advance (Propagator.native_advance) without the GIL, calling
``_native_failed`` when that fails.
"""

import importlib
import json
import math
from pathlib import Path

from pythonfmu import Fmi2Slave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Real

_INFO_FILE = Path(__file__).with_name("python.json")
if not _INFO_FILE.is_file():     # never fall back to whatever "cablestation" the host has
    raise ImportError(f"{_INFO_FILE} is missing: the slave runs only inside a built CableStation FMU")
CORE_PACKAGE = json.loads(_INFO_FILE.read_text())["core"]

_core = importlib.import_module(CORE_PACKAGE)
_case = importlib.import_module(CORE_PACKAGE + ".case")
_eqm = importlib.import_module(CORE_PACKAGE + ".equilibrium")
_linear = importlib.import_module(CORE_PACKAGE + ".linear")
_responses = importlib.import_module(CORE_PACKAGE + ".responses")
_propagator = importlib.import_module(CORE_PACKAGE + ".propagator")
_coords = importlib.import_module(CORE_PACKAGE + ".coords")
_checks = importlib.import_module(CORE_PACKAGE + ".checks")
_nonlinear = importlib.import_module(CORE_PACKAGE + ".nonlinear")
_kernel = importlib.import_module(CORE_PACKAGE + ".core.kernel")
_defaults = importlib.import_module(CORE_PACKAGE + ".defaults")
np = importlib.import_module("numpy")

P, CP, IN, OUT = (Fmi2Causality.parameter, Fmi2Causality.calculatedParameter,
                  Fmi2Causality.input, Fmi2Causality.output)
Q_UNITS = ["rad"] * 3 + ["m"] * 3 + ["rad"] * 3
QDOT_UNITS = ["rad/s"] * 3 + ["m/s"] * 3 + ["rad/s"] * 3
UNITS = {  # unit name -> exponents (kg, m, s, rad) for UnitDefinitions
    "m": (0, 1, 0, 0), "kg": (1, 0, 0, 0), "s": (0, 0, 1, 0), "rad": (0, 0, 0, 1), "N": (1, 1, -2, 0),
    "kg.m2": (1, 2, 0, 0), "rad/s": (0, 0, -1, 1), "m/s": (0, 1, -1, 0), "N.m": (1, 2, -2, 0),
    "N.s/m": (1, 0, -1, 0), "J": (1, 2, -2, 0), "kg.m2/s": (1, 2, -1, 0), "kg/s2": (1, 0, -2, 0),
    "kg.m/s": (1, 1, -1, 0), "kg.m2/s2": (1, 2, -2, 0), "kg.m/s2": (1, 1, -2, 0), "1": (0, 0, 0, 0),
    "kg.m": (1, 1, 0, 0), "kg/s": (1, 0, -1, 0), "W": (1, 2, -3, 0),
}


# ctl (float64): the slave's time t; the native layer may step without Python; the motion
# outputs in the buffer are those at t; so are energy and H (computed by Python when read).
CTL_T, CTL_FAST, CTL_FRESH, CTL_INVARIANTS, CTL_SIZE = range(5)
# native (int64), at native_layout: the addresses of ctl, of the output buffer and of its value
# references (int64), their number; the C-callable advance and its two array arguments (0: none).
NAT_CTL, NAT_OUT, NAT_VRS, NAT_NOUT, NAT_ADVANCE, NAT_ARRAYS, NAT_SCALARS, NAT_SIZE = range(8)
# the outputs Python computes when read (not in the buffer), stale after every step
PYTHON_OUTPUTS = ("energy", "H", "winch_power", "l0_now")


class CableStationError(Exception):
    """A call the FMU refuses, with a message for the user: the native layer logs the message
    and returns fmi2Error."""


class CableStation(Fmi2Slave):
    author = "cablestation"
    description = ("Spinning space station and counterweight joined by elastic cables: nonlinear model "
                   "(paper eqs 1-15) in the spin frame, with its equilibrium and linear model M, C, K")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=_defaults.T_END, step_size=_defaults.DT,
                                           tolerance=_defaults.RTOL)
    log_categories = {
        "logStatusWarning": "Messages with fmi2Warning status.",
        "logStatusDiscard": "Messages with fmi2Discard status.",
        "logStatusError": "Messages with fmi2Error status (bad parameters, integrator failures).",
        "logStatusFatal": "Messages with fmi2Fatal status.",
        "logAll": "All messages.",
    }

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        resources = Path(kwargs.get("resources") or Path(__file__).parent)
        data = json.loads((resources / "case.json").read_text())
        self.modelName = "CableStation"
        self.N = len(data["l0"])
        self.units = {}
        self.p = {k: np.array(v, dtype=float) for k, v in data.items() if k not in ("tension_only", "name")}
        self.case_name = data["name"]
        self.tension_only = bool(data["tension_only"])
        self.linear = False
        self.T1, self.T2 = np.zeros(3), np.zeros(3)
        self.rates, self.cut = np.zeros(self.N), np.zeros(self.N, bool)     # winch and cut inputs
        self._ctl = np.zeros(CTL_SIZE)
        self._buffer = np.full(_kernel.OUT_TENSION + self.N, math.nan)    # the motion outputs (kernel.OUT_*)
        self._buffer_vrs = np.full(len(self._buffer), -1, dtype=np.int64)
        self._native = np.zeros(NAT_SIZE, dtype=np.int64)
        self._advance = None
        self.t = 0.0
        self.mode = "instantiated"       # -> "initialization" -> "stepping" -> "terminated"
        self.tolerance = None            # the host's, from fmi2SetupExperiment, if it defines one
        self.failed = None
        self.out = {}
        self._register_all()
        self._native[[NAT_CTL, NAT_OUT, NAT_VRS, NAT_NOUT]] = (self._ctl.ctypes.data, self._buffer.ctypes.data,
                                                               self._buffer_vrs.ctypes.data, len(self._buffer))
        self.native_layout = self._native.ctypes.data
        self._real_getters = {vr: v.getter for vr, v in self.vars.items() if isinstance(v, Real)}
        self._rtol_set = False
        self._inputs_set = False         # T1 or T2 set since the propagator last took them

    @property
    def t(self):
        """The current communication point [s] (the last successful time)."""
        return float(self._ctl[CTL_T])

    @t.setter
    def t(self, value):
        self._ctl[CTL_T] = value

    # ----------------------------------------------------------------- variables
    def _reg(self, cls, name, causality, unit, description, getter, setter=None, variability=None,
             initial=None, start=None):
        if variability is None:
            variability = {P: Fmi2Variability.fixed, CP: Fmi2Variability.fixed}.get(causality,
                                                                                Fmi2Variability.continuous)
        if initial is None:
            initial = {P: Fmi2Initial.exact, CP: Fmi2Initial.calculated, OUT: Fmi2Initial.calculated}.get(causality)
        kwargs = dict(causality=causality, variability=variability, initial=initial,
                      description=description, getter=getter, setter=setter)
        if start is not None:
            kwargs["start"] = start
        self.register_variable(cls(name, **kwargs), nested=False)
        if unit:
            self.units[name] = unit

    def _param_array(self, key, name, index, unit, description):
        arr = self.p[key]

        def get():
            return float(arr[index])

        def set_(v):
            arr[index] = v
        self._reg(Real, name, P, unit, description, get, set_)

    def _out(self, causality, name, key, index, unit, description):
        out, ctl = self.out, self._ctl

        def get():
            if key in PYTHON_OUTPUTS and not ctl[CTL_INVARIANTS] and hasattr(self, "prop") and not self.failed:
                self._invariants()
            return float(out[key][index]) if key in out else math.nan
        self._reg(Real, name, causality, unit, description, get)

    def _motion_out(self, name, slot, unit, description):
        """An output of the motion, read from the buffer's slot ``slot`` (kernel.OUT_*)."""
        buffer, ctl = self._buffer, self._ctl

        def get():
            if not ctl[CTL_FRESH] and hasattr(self, "prop") and not self.failed:
                self._motion()
            return float(buffer[slot])
        self._reg(Real, name, OUT, unit, description, get)
        self._buffer_vrs[slot] = len(self.vars) - 1          # pythonfmu's value reference of the variable

    def _register_all(self):
        def set_attr(attr):
            return lambda v: setattr(self, attr, v)

        self._param_array("Omega", "spin_rate", (), "rad/s", "Spin rate Omega about z")
        for body in ("body1", "body2"):
            self._param_array(f"{body}.mass", f"{body}.mass", (), "kg", f"Mass of {body}")
            for i in range(3):
                for j in range(3):
                    self._param_array(f"{body}.inertia", f"{body}.inertia[{i + 1},{j + 1}]", (i, j), "kg.m2",
                                      f"Inertia tensor of {body} about its centre, {body} axes")
        for k in range(self.N):
            for i in range(3):
                self._param_array("a", f"cable[{k + 1}].a[{i + 1}]", (k, i), "m",
                                  f"Attachment of cable {k + 1} on body 1, body-1 axes")
            for i in range(3):
                self._param_array("b", f"cable[{k + 1}].b[{i + 1}]", (k, i), "m",
                                  f"Attachment of cable {k + 1} on body 2, body-2 axes")
            self._param_array("AE", f"cable[{k + 1}].AE", (k,), "N", f"Axial stiffness AE of cable {k + 1}")
            self._param_array("l0", f"cable[{k + 1}].l0", (k,), "m", f"Unstretched length of cable {k + 1}")
            self._param_array("damping", f"cable[{k + 1}].damping", (k,), "N.s/m",
                              f"Axial damping of cable {k + 1}")
            self._param_array("cable_mass", f"cable[{k + 1}].mass", (k,), "kg",
                              f"Mass of cable {k + 1} (its halves lumped into the bodies: this FMU was built with "
                              "the cable massless, in one segment)")
        self._reg(Boolean, "tension_only", P, None, "Cables carry no compression (slack below l0)",
                  lambda: self.tension_only, set_attr("tension_only"))
        self._reg(Boolean, "linear", P, None, "Integrate the linear model M, C, K instead of the nonlinear one",
                  lambda: self.linear, set_attr("linear"))
        for i in range(9):
            self._param_array("dq0", f"dq0[{i + 1}]", (i,), Q_UNITS[i],
                              f"Initial deviation of q{i + 1} = {_case.Q_NAMES[i]} from equilibrium")
        for i in range(9):
            self._param_array("dqdot0", f"dqdot0[{i + 1}]", (i,), QDOT_UNITS[i],
                              f"Initial rate of q{i + 1} = {_case.Q_NAMES[i]} (angular: relative to the spin frame, "
                              "body axes)")
        self._param_array("rtol", "rtol", (), "1", "Relative tolerance of the integrator (DOP853)")
        for name, key in (("phi", "eq_phi"), ("R", "eq_R"), ("theta", "eq_theta")):
            for i in range(3):
                self._out(CP, f"eq.{name}[{i + 1}]", key, i, "m" if name == "R" else "rad",
                          f"Equilibrium {name} (Euler 1-2-3 angles or spin-frame position)")
        self._out(CP, "eq.separation", "eq_sep", 0, "m", "Equilibrium distance between the centres")
        for k in range(self.N):
            self._out(CP, f"eq.tension[{k + 1}]", "eq_tension", k, "N", f"Equilibrium tension of cable {k + 1}")
        for name in ("M", "C", "K"):
            for i in range(9):
                for j in range(9):
                    self._out(CP, f"{name}[{i + 1},{j + 1}]", name, (i, j), _matrix_unit(name, i, j),
                              f"Linear model {name} (eq 87), row {_case.Q_NAMES[i]}, column {_case.Q_NAMES[j]}")
        for body, attr in (("1", "T1"), ("2", "T2")):
            for i in range(3):
                arr = getattr(self, attr)

                def get(arr=arr, i=i):
                    return float(arr[i])

                def set_(v, arr=arr, i=i):
                    arr[i] = v
                self._reg(Real, f"T{body}[{i + 1}]", IN, "N.m", f"External torque on body {body}, body-{body} axes",
                          get, set_, start=0.0)
        for k in range(self.N):
            def get(k=k):
                return float(self.rates[k])

            def set_(v, k=k):
                self.rates[k] = v
            self._reg(Real, f"winch[{k + 1}].rate", IN, "m/s", f"Payout rate dl0/dt of cable {k + 1}'s winch, held "
                      "over a communication step (l0 integrates continuously)", get, set_, start=0.0)
        for k in range(self.N):
            def get_cut(k=k):
                return bool(self.cut[k])

            def set_cut(v, k=k):
                self.cut[k] = self.cut[k] or bool(v)
            self._reg(Boolean, f"cable[{k + 1}].cut", IN, None, f"Cable {k + 1} is cut (from the next step on; a cut "
                      "cable stays cut)", get_cut, set_cut, variability=Fmi2Variability.discrete, start=False)
        K = _kernel
        for i in range(9):
            self._motion_out(f"q[{i + 1}]", K.OUT_Q + i, Q_UNITS[i], f"q{i + 1} = {_case.Q_NAMES[i]}")
        for i in range(9):
            self._motion_out(f"qdot[{i + 1}]", K.OUT_QDOT + i, QDOT_UNITS[i], f"Rate of {_case.Q_NAMES[i]}")
        self._motion_out("separation", K.OUT_SEP, "m", "Distance between the centres of mass |R|")
        for body, slot in (("1", K.OUT_OMEGA1), ("2", K.OUT_OMEGA2)):
            for i in range(3):
                self._motion_out(f"omega{body}[{i + 1}]", slot + i, "rad/s",
                                 f"Absolute angular velocity of body {body}, body-{body} axes")
        for k in range(self.N):
            self._motion_out(f"tension[{k + 1}]", K.OUT_TENSION + k, "N", f"Tension of cable {k + 1}")
        for k in range(self.N):
            self._out(OUT, f"cable[{k + 1}].l0_now", "l0_now", k, "m", f"Unstretched length of cable {k + 1} now")
        self._out(OUT, "winch_power", "winch_power", 0, "W", "Power the winches put into the system "
                  "(docs/winches.md); energy changes by its integral")
        self._out(OUT, "energy", "energy", 0, "J", "Total energy (kinetic, inertial velocities, plus strain)")
        for i in range(3):
            self._out(OUT, f"H[{i + 1}]", "H", i, "kg.m2/s", "Angular momentum about the system centre, inertial")

    # ----------------------------------------------------------------- model description
    def to_xml(self, model_options=None):
        """pythonfmu's description plus what it leaves out: units, InitialUnknowns."""
        from xml.etree.ElementTree import Element, SubElement

        root = super().to_xml(model_options or {})
        units = Element("UnitDefinitions")
        for name in sorted(set(self.units.values())):
            u = SubElement(units, "Unit", {"name": name})
            kg, m, s, rad = UNITS[name]
            attrs = {k: str(v) for k, v in (("kg", kg), ("m", m), ("s", s), ("rad", rad)) if v}
            SubElement(u, "BaseUnit", attrs)
        root.insert(list(root).index(root.find("CoSimulation")) + 1, units)
        initial_unknowns = []
        for index, sv in enumerate(root.find("ModelVariables"), start=1):
            name = sv.get("name")
            real = sv.find("Real")
            if real is not None and name in self.units:
                real.set("unit", self.units[name])
            if sv.get("causality") in ("output", "calculatedParameter"):
                initial_unknowns.append(index)
        structure = root.find("ModelStructure")
        if initial_unknowns:
            node = SubElement(structure, "InitialUnknowns")
            for index in initial_unknowns:
                SubElement(node, "Unknown", {"index": str(index)})
        return root

    # ----------------------------------------------------------------- FMI calls
    def get_real(self, vrs):
        """Values of the Real variables ``vrs`` (one call per fmi2GetReal)."""
        try:
            getters = [self._real_getters[vr] for vr in vrs]
        except KeyError as exc:
            raise CableStationError(f"value reference {exc.args[0]} is not a Real variable") from None
        return [float(g()) for g in getters]

    def set_real(self, vrs, values):
        changes = self._changes(vrs, [float(v) for v in values], Real)
        for var, value in changes:
            if var.causality == IN and not math.isfinite(value):
                raise CableStationError(f"{var.name}: must be finite, got {value}")
        for var, value in changes:
            self._inputs_set |= var.causality == IN and value != var.getter()
            var.setter(value)
            self._rtol_set |= var.name == "rtol"
        self._allow_native()

    def set_boolean(self, vrs, values):
        for var, value in self._changes(vrs, [bool(v) for v in values], Boolean):
            self._inputs_set |= var.causality == IN and value != var.getter()
            var.setter(value)
        self._allow_native()

    def _changes(self, vrs, values, kind):
        """(variable, value) pairs to set, if FMI 2.0 allows each now (sec 3.2.3): fixed parameters
        until initialisation ends (afterwards only to the value they have, as hosts that replay an
        input file at every step do), inputs until fmi2Terminate, nothing else."""
        changes = []
        for vr, value in zip(vrs, values, strict=True):
            var = self.vars.get(vr)
            if not isinstance(var, kind):
                raise CableStationError(f"value reference {vr} is not a {kind.__name__} variable")
            if var.causality == P:
                if self.mode not in ("instantiated", "initialization"):
                    if value == var.getter():
                        continue
                    raise CableStationError(f"{var.name} = {value}: a fixed parameter cannot be changed after "
                                            f"initialisation (it stays {var.getter()}); use fmi2Reset to start again")
            elif var.causality == IN:
                if self.mode == "terminated":
                    raise CableStationError(f"{var.name}: cannot be set after fmi2Terminate")
            else:
                raise CableStationError(f"{var.name}: an {var.causality.name} cannot be set")
            changes.append((var, value))
        return changes

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        if tolerance is not None:
            try:
                _checks.rtol(tolerance, "tolerance")
            except ValueError as exc:
                raise CableStationError(f"fmi2SetupExperiment: tolerance = {tolerance} cannot be the "
                                        f"integrator's rtol ({exc})") from None
        self.t = float(start_time)
        self.tolerance = tolerance

    def enter_initialization_mode(self):
        self.mode = "initialization"

    def exit_initialization_mode(self):
        self.mode = "stepping"
        try:
            self._initialize()
        except Exception as exc:
            self.failed = f"initialisation failed: {exc}"
            if isinstance(exc, _core.CablestationError):
                raise CableStationError(self.failed) from None
            raise
        finally:
            self._allow_native()

    def terminate(self):
        self.mode = "terminated"
        self._allow_native()

    def _allow_native(self):
        """Whether the native layer may step without Python from now on (ctl[CTL_FAST])."""
        self._ctl[CTL_FAST] = float(self._advance is not None and self.mode == "stepping" and not self.failed
                                    and not self.linear and not self._inputs_set)

    def _initialize(self):
        p = self.p
        problems = [f"{var.name}: must be finite, got {var.getter()}" for var in self.vars.values()
                    if var.causality == P and isinstance(var, Real) and not math.isfinite(var.getter())]
        if problems:
            raise _core.CaseError(problems, self.case_name)
        case = _case.Case(name=self.case_name,
                          body1=_case.Body(float(p["body1.mass"]), p["body1.inertia"].copy()),
                          body2=_case.Body(float(p["body2.mass"]), p["body2.inertia"].copy()),
                          a=p["a"].copy(), b=p["b"].copy(), AE=p["AE"].copy(), l0=p["l0"].copy(),
                          damping=p["damping"].copy(), Omega=float(p["Omega"]), tension_only=self.tension_only,
                          cable_mass=p["cable_mass"].copy(), segments=np.ones(self.N, int))
        rtol = _checks.rtol(float(p["rtol"]))
        if self.tolerance is not None:
            if self._rtol_set and self.tolerance != rtol:
                self.log(f"rtol = {rtol} is overridden by the tolerance {self.tolerance} the host gave "
                         "fmi2SetupExperiment", Fmi2Status.warning)
            rtol = float(self.tolerance)
        e = _eqm.solve(case)
        lm = _linear.linearize(case, e)
        self.case, self.eq, self.lm = case, e, lm
        self.model = _nonlinear.Model(case)
        y0 = _coords.state_from_q(e, case.Omega, p["dq0"], p["dqdot0"])
        self.prop = _propagator.Propagator(self.model, self.t, y0, rtol, _propagator.tolerance_scale(case, e, y0))
        self.prop.set_input(self.T1, self.T2, self.rates, self.cut)
        self.x = np.r_[p["dq0"], p["dqdot0"]]
        self._linear_maps = {}
        self._E = _kernel.equilibrium_params(e.A, e.B, e.R)
        self._advance = None
        if not self.linear:
            try:
                self._advance = self.prop.native_advance(self._E, self._buffer)
            except Exception as exc:     # a cache that cannot be written, say: slower, not wrong
                self.log(f"every step goes through Python: the compiled step is unavailable ({exc})",
                         Fmi2Status.warning)
        if self._advance is not None:
            a = self._advance
            self._native[[NAT_ADVANCE, NAT_ARRAYS, NAT_SCALARS]] = (a.address, a.arrays.ctypes.data,
                                                                    a.scalars.ctypes.data)
        self.out.update(eq_phi=e.phi, eq_R=e.R, eq_theta=e.theta, eq_sep=[e.separation], eq_tension=e.tensions,
                        M=lm.M, C=lm.C, K=lm.K)
        if e.slack:
            self.log(f"cables {[i + 1 for i in e.slack]} are slack at equilibrium", Fmi2Status.warning)
        self._ctl[[CTL_FRESH, CTL_INVARIANTS]] = 0.0

    def do_step(self, current_time, step_size):
        """Advance to current_time + step_size; False (fmi2Discard) if the integrator fails there,
        the FMU then staying at current_time."""
        if self.failed:
            raise CableStationError(f"cannot step: {self.failed}")
        if self.mode != "stepping":
            raise CableStationError(f"fmi2DoStep in the {self.mode} state: initialise first")
        if abs(current_time - self.t) > 1e-9 * max(1.0, abs(self.t)):
            raise CableStationError(f"doStep from t = {current_time} s, but the FMU is at t = {self.t} s "
                                    "(fmi2SetFMUstate goes back to a saved state)")
        if not (step_size > 0 and math.isfinite(step_size)):
            raise CableStationError(f"communication step size must be finite and > 0, got {step_size}")
        t1 = current_time + step_size
        try:
            if self.linear:
                # The library's exact one-step map for this step size (cached: one expm each).
                key = round(step_size, 12)
                if key not in self._linear_maps:
                    self._linear_maps[key] = _responses.linear_propagator(self.lm, step_size)
                Phi, Gam = self._linear_maps[key]
                if np.any(self.rates != 0) or np.any(self.cut):
                    raise CableStationError("winch[k].rate, cable[k].cut: the linear mode takes no winch or cut "
                                            "inputs (they drive the nonlinear model)")
                self.x = Phi @ self.x + Gam @ np.r_[self.T1, self.T2]
            else:
                if self._inputs_set:
                    # restarts the integrator if they changed
                    self.prop.set_input(self.T1, self.T2, self.rates, self.cut)
                    self._inputs_set = False
                self.prop.advance(t1)
        except _core.SimulationError as exc:
            return self._step_failed(current_time, exc)
        finally:
            self._allow_native()
        self.t = t1
        self._ctl[[CTL_FRESH, CTL_INVARIANTS]] = 0.0
        return True

    def _step_failed(self, current_time, exc):
        self.log(f"step from t = {current_time} s failed: {exc}", Fmi2Status.discard)
        return False

    def _native_failed(self, current_time, step_size, code):
        """The native layer's step from current_time returned ``code`` (compiled.FAILED + the
        kernel's status, or 0 if compiled code raised): the FMU stays at current_time; False
        (fmi2Discard) with the reason logged, or do_step's own answer after a raise."""
        K = importlib.import_module(CORE_PACKAGE + ".compiled")
        if code >= K.FAILED:
            return self._step_failed(current_time, self.prop.failure(int(code) - K.FAILED, current_time + step_size))
        self.prop.restart()
        return self.do_step(current_time, step_size)

    def _motion(self):
        """The motion outputs at the current point into the buffer: kernel.state_outputs on
        the propagator's path (as the native layer's step computes them), or the linear model's."""
        if self.linear:
            r = _responses.linear_outputs(self.lm, np.array([self.t]), self.x[None, :9], self.x[None, 9:])
            self._buffer[:] = np.concatenate([r.q[0], r.qdot[0], r.separation, r.omega1[0], r.omega2[0],
                                              r.tensions[0]])
        else:
            self.prop.state_outputs(self._E, self._buffer)
        self._ctl[CTL_FRESH] = 1.0

    def _invariants(self):
        """Energy, angular momentum, winch power and the cables' l0 at the current point (computed
        only when one is read)."""
        y = (_coords.state_from_q(self.eq, self.case.Omega, self.x[:9], self.x[9:]) if self.linear
             else self.prop.y)
        cab = self.model.cables_at(self.t)
        self.out.update(energy=[self.model.energy(y, cab)], H=self.model.angular_momentum(self.t, y),
                        winch_power=[0.0 if self.linear else self.model.winch_power(y[None, :], cab)[0]],
                        l0_now=self.case.l0 if self.linear else self.prop.l0)
        self._ctl[CTL_INVARIANTS] = 1.0

    # ----------------------------------------------------------------- FMU state
    def _get_fmu_state(self):
        state = {"t": self.t, "mode": self.mode, "failed": self.failed, "T1": self.T1.tolist(),
                 "T2": self.T2.tolist(), "rates": self.rates.tolist(), "cut": self.cut.tolist()}
        if hasattr(self, "prop"):
            state |= {"prop": self.prop.save(), "x": self.x.tolist()}
        return state

    def _set_fmu_state(self, state):
        self.t, self.mode, self.failed = state["t"], state["mode"], state["failed"]
        self.T1[:], self.T2[:] = state["T1"], state["T2"]
        self.rates[:], self.cut[:] = state["rates"], state["cut"]
        if "prop" in state:
            self.prop.restore(state["prop"])
            self.x = np.array(state["x"])
        self._ctl[[CTL_FRESH, CTL_INVARIANTS]] = 0.0
        self._inputs_set = True
        self._allow_native()


def _matrix_unit(name, i, j):
    """Units of M, C, K entries: rows are torques or forces, columns angles or lengths."""
    row_ang, col_ang = i not in (3, 4, 5), j not in (3, 4, 5)
    mass = {(True, True): "kg.m2", (False, False): "kg", (True, False): "kg.m", (False, True): "kg.m"}
    base = mass[(row_ang, col_ang)]
    return {"M": base, "C": base + "/s", "K": base + "/s2"}[name]
