"""Numbers for people: SI values shown with the case's own declared units beside them.

The one place where output is converted for display. The factors come from the case file
(:mod:`cablestation.caseio` converted them exactly to SI with pint when it read the file and
keeps them in ``Case.units``), so nothing here imports pint. JSON, CSV and Parquet stay SI.
"""

SI = {"length": "m", "mass": "kg", "inertia": "kg*m**2", "force": "N", "angle": "rad", "time": "s",
      "rate": "rad/s", "torque": "N*m", "damping": "N*s/m",
      "velocity": "m/s"}


def number(x, digits=6):
    """``%g``-style: ``digits`` significant figures, no fixed decimals."""
    return f"{float(x):.{digits}g}"


def declared(case, kind):
    """(unit name, SI per unit) the case declares for ``kind``, or None (SI, or not declared).

    ``rate`` is derived from the declared angle and time units, ``torque`` from force and length.
    """
    units = getattr(case, "units", None) or {}
    if kind == "rate" and ("angle" in units or "time" in units):
        (an, af), (tn, tf) = units.get("angle", ("rad", 1.0)), units.get("time", ("s", 1.0))
        return f"{an}/{tn}", af / tf
    if kind == "torque" and ("force" in units or "length" in units):
        (fn, ff), (ln, lf) = units.get("force", ("N", 1.0)), units.get("length", ("m", 1.0))
        return f"{fn}*{ln}", ff * lf
    if kind == "velocity" and ("length" in units or "time" in units):
        (ln, lf), (tn, tf) = units.get("length", ("m", 1.0)), units.get("time", ("s", 1.0))
        return f"{ln}/{tn}", lf / tf
    if kind == "damping" and ("force" in units or "length" in units or "time" in units):
        (fn, ff), (ln, lf) = units.get("force", ("N", 1.0)), units.get("length", ("m", 1.0))
        tn, tf = units.get("time", ("s", 1.0))
        return f"{fn}*{tn}/{ln}", ff * tf / lf
    got = units.get(kind)
    if got is None or got[0] == SI.get(kind):
        return None
    return got


def quantity(value, kind, case, digits=6):
    """'58.1205 m (190.684 ft)': the SI value with its unit, then the declared one if any."""
    text = f"{number(value, digits)} {SI[kind]}"
    d = declared(case, kind)
    if d is not None:
        text += f" ({number(value / d[1], digits)} {d[0]})"
    return text


def values(vec, kind, case, digits=6):
    """A vector in SI and, in brackets, in the declared unit: '[1, 2] m ([3.28, 6.56] ft)'."""
    si = ", ".join(number(v, digits) for v in vec)
    text = f"[{si}] {SI[kind]}"
    d = declared(case, kind)
    if d is not None:
        text += " ([" + ", ".join(number(v / d[1], digits) for v in vec) + f"] {d[0]})"
    return text


def display_unit(case, kind):
    """(unit name, SI per unit) in which a figure shows ``kind``: the case's declared unit, else SI."""
    return declared(case, kind) or (SI[kind], 1.0)


def _body_lines(case, key, body, indent="  "):
    return ([f"{indent}{key}.mass    {quantity(body.mass, 'mass', case)}"]
            + [f"{indent}{key}.inertia row {i + 1}  {values(row, 'inertia', case)}"
               for i, row in enumerate(body.inertia)])


def case_lines(case):
    """Every field of a case, in SI and, in brackets, in the units its file declares.

    A case whose cables have mass (docs/cables.md) shows the bodies and attachments as declared,
    each cable's mass and segments, then the lumped bodies the models use: each cable's two end
    halves m_i / (2 M_i) added at its attachments, the new centres of mass c (body axes, from
    the declared centre), the inertias about them and the attachments re-expressed about them
    (a - c1, b - c2), as :func:`cablestation.case.lump` computes them.
    """
    import numpy as np

    def q_parts(v, angle, length):
        return (f"phi' {values(v[0:3], angle, case)}, r {values(v[3:6], length, case)}, "
                f"theta' {values(v[6:9], angle, case)}")

    d = case.declared
    units = ", ".join(f"{k} = {n}" for k, (n, _) in case.units.items()) or "SI (none declared)"
    out = [f"Case {case.name}" + (f": {case.description}" if case.description else ""),
           f"  units declared: {units}",
           f"  tension_only  {str(case.tension_only).lower()}",
           f"  spin_rate     {quantity(case.Omega, 'rate', case)}"]
    if d is not None:
        out.append("  bodies and attachments as declared (the lumped ones the models use follow the cables):")
    for key in ("body1", "body2"):
        out += _body_lines(case, key, getattr(d if d is not None else case, key))
    a, b = (d.a, d.b) if d is not None else (case.a, case.b)
    for i in range(case.N):
        m, M = float(case.cable_mass[i]), int(case.segments[i])
        out.append(f"  cable[{i + 1}]  a {values(a[i], 'length', case)}; b {values(b[i], 'length', case)}")
        out.append(f"            AE {quantity(case.AE[i], 'force', case)}; "
                   f"l0 {quantity(case.l0[i], 'length', case)}; "
                   f"damping {quantity(case.damping[i], 'damping', case)}")
        if m > 0:
            nodes = (f"{M - 1} nodes of {quantity(m / M, 'mass', case)}, " if M > 1 else "no node, ")
            detail = f"{nodes}{quantity(m / (2 * M), 'mass', case)} lumped into each body"
        else:
            detail = "massless"
        out.append(f"            mass {quantity(m, 'mass', case)}; segments {M} ({detail})")
    if d is not None:
        out.append("  lumped bodies (what the models use: each cable's end halves at its attachments; "
                   "centre from the declared one, body axes; inertia about the new centre):")
        for key, c in (("body1", d.c1), ("body2", d.c2)):
            out += _body_lines(case, key, getattr(case, key), "    ")
            out.append(f"    {key}.centre  {values(c, 'length', case)}")
        for i in range(case.N):
            out.append(f"    cable[{i + 1}]  a {values(case.a[i], 'length', case)}; "
                       f"b {values(case.b[i], 'length', case)} (about the new centres)")
    for name, sc in case.scenarios.items():
        where = f"  scenario.{name}"
        out.append(f"{where}.t_end  {quantity(sc.t_end, 'time', case)}")
        if sc.separation is not None:
            out.append(f"{where}.separation  {quantity(sc.separation, 'length', case)}")
        out.append(f"{where}.dq     {q_parts(np.asarray(sc.dq), 'angle', 'length')}")
        out.append(f"{where}.rates  {q_parts(np.asarray(sc.rates), 'rate', 'velocity')}")
        for w in sc.winch:
            out.append(f"{where}.winch cable {w.cable}: t {values(w.t, 'time', case)}, "
                       f"l0 {values(w.l0, 'length', case)}")
        for c in sc.cut:
            out.append(f"{where}.cut cable {c.cable} at {quantity(c.t, 'time', case)}")
    return out
