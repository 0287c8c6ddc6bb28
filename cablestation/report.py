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
