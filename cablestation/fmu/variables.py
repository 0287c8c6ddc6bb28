"""The FMU's variables, in one table: names, value references, types, causality, variability,
units, descriptions, and where each value lives in an instance's block
(:mod:`cablestation.core.instance`).

Everything else that names an FMU variable is generated from here or reads it: the
modelDescription.xml, the FMI layer's C header, the start values of a build and the sweep's
parameter grammar (:func:`parameter_names`).
"""

import functools
from dataclasses import dataclass

import numpy as np

from ..case import Q_NAMES
from ..core import design, instance, invariants
from ..core import kernel as K
from ..linear import node_names

Q_UNITS = ("rad",) * 3 + ("m",) * 3 + ("rad",) * 3
QDOT_UNITS = ("rad/s",) * 3 + ("m/s",) * 3 + ("rad/s",) * 3
UNITS = {  # unit name -> exponents (kg, m, s, rad) for UnitDefinitions
    "m": (0, 1, 0, 0), "kg": (1, 0, 0, 0), "s": (0, 0, 1, 0), "rad": (0, 0, 0, 1), "N": (1, 1, -2, 0),
    "kg.m2": (1, 2, 0, 0), "rad/s": (0, 0, -1, 1), "m/s": (0, 1, -1, 0), "N.m": (1, 2, -2, 0),
    "N.s/m": (1, 0, -1, 0), "J": (1, 2, -2, 0), "kg.m2/s": (1, 2, -1, 0), "kg/s2": (1, 0, -2, 0),
    "kg.m/s": (1, 1, -1, 0), "kg.m2/s2": (1, 2, -2, 0), "kg.m/s2": (1, 1, -2, 0), "1": (0, 0, 0, 0),
    "kg.m": (1, 1, 0, 0), "kg/s": (1, 0, -1, 0), "W": (1, 2, -3, 0), "1/s": (0, 0, -1, 0),
    "rad/s2": (0, 0, -2, 1), "m/s2": (0, 1, -2, 0),
}
STATE_PARTS = (("quat1", 4, "1", "Quaternion of body 1's attitude (eq 9)"),
               ("omega1", 3, "rad/s", "Absolute angular velocity of body 1, body-1 axes"),
               ("R", 3, "m", "Position of body 2's centre relative to body 1's, spin frame"),
               ("Rdot", 3, "m/s", "dR/dt in the spin frame"),
               ("quat2", 4, "1", "Quaternion of body 2's attitude (eq 10)"),
               ("omega2", 3, "rad/s", "Absolute angular velocity of body 2, body-2 axes"))
"""The nonlinear state (cablestation.nonlinear.SLICES), Model Exchange's continuous states."""


@dataclass(frozen=True)
class Variable:
    """One FMU variable. ``region`` and ``index`` say where it lives in the block; ``vr`` is its
    value reference among the variables of its type."""

    name: str
    type: str                  # "Real" or "Boolean"
    causality: str             # parameter, calculatedParameter, input, output, local
    variability: str           # fixed, tunable, discrete, continuous
    unit: str | None
    description: str
    region: str
    index: int
    vr: int = -1
    derivative_of: str | None = None      # Model Exchange: the state this variable is the derivative of

    @property
    def initial(self):
        """The initial attribute FMI 2.0 allows for the variable (none for inputs)."""
        return {"parameter": "exact", "calculatedParameter": "calculated", "output": "calculated",
                "local": "calculated"}.get(self.causality)


def _matrix_unit(name, i, j):
    """Units of M, C, K entries: rows are torques or forces, columns angles or lengths (the rotations
    φ', θ' are q's first and third triples; r and the nodes' coordinates are lengths)."""
    row_ang, col_ang = i < 3 or 6 <= i < 9, j < 3 or 6 <= j < 9
    base = {(True, True): "kg.m2", (False, False): "kg", (True, False): "kg.m", (False, True): "kg.m"}[
        (row_ang, col_ang)]
    return {"M": base, "C": base + "/s", "K": base + "/s2"}[name]


def nodes_of(segments):
    """The interior nodes in all of cables with ``segments`` (M_i each; 1 for a massless cable)."""
    return int(sum(int(M) - 1 for M in segments))


def segments_of(data):
    """The segment count of each cable of the start values ``data`` (structural: fixed at build)."""
    return tuple(int(M) for M in data.get("segments", [1] * len(data["l0"])))


def q_names(segments):
    """The names of q's coordinates: the paper's 9, then each heavy cable's nodes."""
    return Q_NAMES + node_names([M - 1 for M in segments])


def table(n, segments=None):
    """The variables of an FMU with n cables of ``segments`` (M_i each, None: all 1, the massless
    model), with value references assigned per type in table order."""
    segments = tuple(segments) if segments is not None else (1,) * n
    nodes = nodes_of(segments)
    dim = 9 + 3 * nodes
    names_q = q_names(segments)
    v = []

    def add(name, type_, causality, variability, unit, description, region, index, derivative_of=None):
        v.append(Variable(name, type_, causality, variability, unit, description, region, index,
                          derivative_of=derivative_of))

    def par(name, unit, description, index, region="design", type_="Real"):
        add(name, type_, "parameter", "fixed", unit, description, region, index)

    par("spin_rate", "rad/s", "Spin rate Omega about z", design.D_OMEGA)
    for body, (d_m, d_i) in (("body1", (design.D_M1, design.D_I1)), ("body2", (design.D_M2, design.D_I2))):
        par(f"{body}.mass", "kg", f"Mass of {body}", d_m)
        for i in range(3):
            for j in range(3):
                par(f"{body}.inertia[{i + 1},{j + 1}]", "kg.m2", f"Inertia tensor of {body} about its centre, "
                    f"{body} axes", d_i + 3 * i + j)
    for k in range(n):
        o = design.D_CAB + design.DCAB * k
        for i in range(3):
            par(f"cable[{k + 1}].a[{i + 1}]", "m", f"Attachment of cable {k + 1} on body 1, body-1 axes",
                o + design.DC_A + i)
        for i in range(3):
            par(f"cable[{k + 1}].b[{i + 1}]", "m", f"Attachment of cable {k + 1} on body 2, body-2 axes",
                o + design.DC_B + i)
        par(f"cable[{k + 1}].AE", "N", f"Axial stiffness AE of cable {k + 1}", o + design.DC_AE)
        par(f"cable[{k + 1}].l0", "m", f"Unstretched length of cable {k + 1}", o + design.DC_L0)
        par(f"cable[{k + 1}].damping", "N.s/m", f"Axial damping of cable {k + 1}", o + design.DC_C)
        par(f"cable[{k + 1}].mass", "kg", f"Mass of cable {k + 1}" + (
            f", in {segments[k]} segments (fixed at build; docs/cables.md)" if segments[k] > 1 else
            " (its halves lumped into the bodies: this FMU was built with the cable massless, in one segment)"),
            o + design.DC_MASS)
    par("tension_only", None, "Cables carry no compression (slack below l0)", design.D_TENSION_ONLY,
        type_="Boolean")
    par("linear", None, "Integrate the linear model M, C, K instead of the nonlinear one", 0, "linear", "Boolean")
    for i in range(9):
        par(f"dq0[{i + 1}]", Q_UNITS[i], f"Initial deviation of q{i + 1} = {Q_NAMES[i]} from equilibrium", i, "dq0")
    for i in range(9):
        par(f"dqdot0[{i + 1}]", QDOT_UNITS[i], f"Initial rate of q{i + 1} = {Q_NAMES[i]} (angular: relative to "
            "the spin frame, body axes)", i, "dqdot0")
    par("rtol", "1", "Relative tolerance of the integrator (DOP853)", 0, "rtol")
    par("orbit.rate", "rad/s", "Rate n of the circular orbit of the system's centre of mass (0: no orbit; "
        "docs/orbit.md)", 0, "orbit")
    par("orbit.tilt", "rad", "Tilt of the orbit normal from the spin axis, about x", 1, "orbit")
    par("orbit.anomaly", "rad", "Anomaly of the local vertical at t = 0, from the line of nodes x", 2, "orbit")

    def calc(name, unit, description, region, index):
        add(name, "Real", "calculatedParameter", "fixed", unit, description, region, index)

    for name, o, unit in (("phi", 0, "rad"), ("R", 3, "m"), ("theta", 6, "rad")):
        for i in range(3):
            calc(f"eq.{name}[{i + 1}]", unit, f"Equilibrium {name} (Euler 1-2-3 angles or spin-frame position)",
                 "eq_p", o + i)
    calc("eq.separation", "m", "Equilibrium distance between the centres", "eq_separation", 0)
    for k in range(n):
        calc(f"eq.tension[{k + 1}]", "N", f"Equilibrium tension of cable {k + 1} (at body 1)", "eq_tension", k)
    if nodes:
        for k in range(n):
            calc(f"eq.tension_b[{k + 1}]", "N", f"Equilibrium tension of cable {k + 1} at body 2", "eq_tension_b", k)
        for k in range(n):
            calc(f"eq.deflection[{k + 1}]", "m", f"Equilibrium bow of cable {k + 1}: the largest distance of a node "
                 "from the chord between the attachments", "eq_deflection", k)
        j = 0
        for k, M in enumerate(segments):
            for node in range(M - 1):
                for i in range(3):
                    calc(f"eq.cable[{k + 1}].node[{node + 1}].x[{i + 1}]", "m", f"Equilibrium position of node "
                         f"{node + 1} of cable {k + 1}, spin frame about the system's centre of mass", "eq_nodes",
                         3 * j + i)
                j += 1
    # With nodes M, C and K hold 3 dim² numbers. As calculated parameters each would be an initial
    # unknown that a host orders in its initialisation graph (OMSimulator 3.0 took 150 s to load
    # fig3 with 4-segment cables, 6,466 variables, against 1.3 s with these as locals: docs/fmu.md);
    # as locals, fixed and calculated at initialisation, a host reads them all the same.
    causality = "local" if nodes else "calculatedParameter"
    for name in ("M", "C", "K"):
        for i in range(dim):
            for j in range(dim):
                add(f"{name}[{i + 1},{j + 1}]", "Real", causality, "fixed", _matrix_unit(name, i, j),
                    f"Linear model {name} (eq 87), row {names_q[i]}, column {names_q[j]}", name, dim * i + j)

    for body in (1, 2):
        for i in range(3):
            add(f"T{body}[{i + 1}]", "Real", "input", "continuous", "N.m",
                f"External torque on body {body}, body-{body} axes", "inputs", 3 * (body - 1) + i)
    for k in range(n):
        add(f"winch[{k + 1}].rate", "Real", "input", "continuous", "m/s", f"Payout rate dl0/dt of cable {k + 1}'s "
            "winch, held over a communication step (l0 integrates continuously)", "inputs", 6 + k)
    for k in range(n):
        add(f"cable[{k + 1}].cut", "Boolean", "input", "discrete", None, f"Cable {k + 1} is cut (from the next step "
            "or event on; a cut cable stays cut)", "inputs", 6 + n + k)

    def out(name, unit, description, region, index):
        add(name, "Real", "output", "continuous", unit, description, region, index)

    for i in range(9):
        out(f"q[{i + 1}]", Q_UNITS[i], f"q{i + 1} = {Q_NAMES[i]}", "out", K.OUT_Q + i)
    for i in range(9):
        out(f"qdot[{i + 1}]", QDOT_UNITS[i], f"Rate of {Q_NAMES[i]}", "out", K.OUT_QDOT + i)
    out("separation", "m", "Distance between the centres of mass |R|", "out", K.OUT_SEP)
    for body, slot in ((1, K.OUT_OMEGA1), (2, K.OUT_OMEGA2)):
        for i in range(3):
            out(f"omega{body}[{i + 1}]", "rad/s", f"Absolute angular velocity of body {body}, body-{body} axes", "out",
                slot + i)
    for k in range(n):
        out(f"tension[{k + 1}]", "N", f"Tension of cable {k + 1}" + (" at body 1" if nodes else ""), "out",
            K.OUT_TENSION + k)
    if nodes:
        for k in range(n):
            out(f"tension_b[{k + 1}]", "N", f"Tension of cable {k + 1} at body 2", "out", K.OUT_TENSION + n + k)
        for k in range(n):
            out(f"cable[{k + 1}].deflection", "m", f"Largest distance of a node of cable {k + 1} from the chord "
                "between its attachments (0 for a massless cable)", "out", K.OUT_TENSION + 2 * n + k)
    for k in range(n):
        out(f"cable[{k + 1}].l0_now", "m", f"Unstretched length of cable {k + 1} now", "inv", invariants.INV_L0 + k)
    out("winch_power", "W", "Power the winches put into the system (docs/winches.md); energy changes by its "
        "integral", "inv", invariants.INV_WINCH_POWER)
    out("energy", "J", "Total energy (kinetic, inertial velocities, plus strain)", "inv", invariants.INV_ENERGY)
    for i in range(3):
        out(f"H[{i + 1}]", "kg.m2/s", "Angular momentum about the system centre, inertial", "inv",
            invariants.INV_H + i)
    out("jacobi", "J", "Jacobi integral J = T + V - n h.H, conserved on an orbit (the energy off orbit; "
        "docs/orbit.md)", "orbit_out", 0)
    for i in range(3):
        out(f"spin_axis[{i + 1}]", "1", "Inertial direction of the system's angular momentum", "orbit_out", 1 + i)

    states = [(f"state.{part}[{i + 1}]", unit, description) for part, size, unit, description in STATE_PARTS
              for i in range(size)]
    for xv, unit, what in (("x", "m", "Position"), ("v", "m/s", "Velocity")):
        for k, M in enumerate(segments):
            for node in range(M - 1):
                states += [(f"state.cable[{k + 1}].node[{node + 1}].{xv}[{i + 1}]", unit,
                            f"{what} of node {node + 1} of cable {k + 1}, spin frame about the system's centre of "
                            "mass") for i in range(3)]
    for at, (name, unit, description) in enumerate(states):
        add(name, "Real", "local", "continuous", unit, description, "y", at)
    for at, (name, unit, _) in enumerate(states):
        add(f"der({name})", "Real", "local", "continuous", _derivative_unit(unit), f"Time derivative of {name}",
            "dx", at, derivative_of=name)

    counters = {"Real": 0, "Boolean": 0}
    numbered = []
    for var in v:
        numbered.append(Variable(**{**var.__dict__, "vr": counters[var.type]}))
        counters[var.type] += 1
    return numbered


def _derivative_unit(unit):
    return {"1": "1/s", "rad/s": "rad/s2", "m": "m/s", "m/s": "m/s2"}[unit]


def parameter_names(n, segments=None):
    """The names of the FMU's parameters for n cables (the sweep's parameter grammar reads them)."""
    return [v.name for v in table(n, segments) if v.causality == "parameter"]


def offsets(variables, n, segments=None):
    """Each variable's offset in the block of an instance with n cables of ``segments``."""
    regions, _ = instance.layout(n, nodes_of(segments or (1,) * n))
    return [regions[v.region][0] + v.index for v in variables]


def start_block(data):
    """A fresh instance's block with the start values of ``data`` (:func:`cablestation.fmu.case_data`)."""
    n = len(data["l0"])
    segments = segments_of(data)
    m = instance.new_block(n, nodes_of(segments))
    regions, _ = instance.layout(n, nodes_of(segments))

    def put(region, values):
        o, size = regions[region]
        values = np.asarray(values, float).ravel()
        if values.size != size:
            raise ValueError(f"{region}: expected {size} values, got {values.size}")
        m[o:o + size] = values

    d = np.zeros(design.design_size(n))
    d[design.D_OMEGA], d[design.D_M1], d[design.D_M2] = data["Omega"], data["body1.mass"], data["body2.mass"]
    d[design.D_I1:design.D_I1 + 9] = np.ravel(data["body1.inertia"])
    d[design.D_I2:design.D_I2 + 9] = np.ravel(data["body2.inertia"])
    d[design.D_TENSION_ONLY] = float(data["tension_only"])
    for k in range(n):
        o = design.D_CAB + design.DCAB * k
        d[o + design.DC_A:o + design.DC_A + 3] = data["a"][k]
        d[o + design.DC_B:o + design.DC_B + 3] = data["b"][k]
        d[o + design.DC_AE], d[o + design.DC_L0], d[o + design.DC_C] = (data["AE"][k], data["l0"][k],
                                                                      data["damping"][k])
        d[o + design.DC_MASS] = data.get("cable_mass", [0.0] * n)[k]
        d[o + design.DC_SEG] = segments[k]
    put("design", d)
    put("dq0", data["dq0"])
    put("dqdot0", data["dqdot0"])
    put("rtol", [data["rtol"]])
    put("orbit", data.get("orbit", [0.0, 0.0, 0.0]))
    return m


def start_values(data):
    """{name: start value} of every parameter for the start values ``data`` (:func:`cablestation.fmu.case_data`),
    read off the start block, so that a host can set a case's values by the FMU's names."""
    n, segments = len(data["l0"]), segments_of(data)
    block = start_block(data)
    table = [v for v in _table(n, segments) if v.causality == "parameter"]
    return {v.name: bool(block[o]) if v.type == "Boolean" else float(block[o])
            for v, o in zip(table, offsets(table, n, segments), strict=True)}


@functools.lru_cache(maxsize=8)
def _table(n, segments):
    return table(n, segments)
