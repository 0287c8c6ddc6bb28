"""The spin axis of fig3 at 400 km over 24 h, against the averaged rigid-body precession rate
(docs/orbit.md): ``python examples/orbit_spin_axis.py [OUT.png]`` (default docs/orbit.png).

Prints the measured and the averaged rates and the Jacobi integral's largest relative change.
"""

import sys
from dataclasses import replace

import numpy as np

import cablestation as cs
from cablestation.case import Orbit
from cablestation.core import orbit as gg

RATE = 0.00113                     # rad/s, 400 km (issue 20)
TILT = np.radians(30.0)
HOURS = 24.0


def main(out="docs/orbit.png"):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    case = replace(cs.load_case("fig3"), orbit=Orbit(RATE, TILT, 0.0))
    st = cs.Station(case)
    r = st.simulate(q0=np.zeros(9), qdot0=np.zeros(9), t_end=HOURS * 3600.0, dt=60.0)
    e = st.equilibrium
    R = np.asarray(e.R)
    I = (e.A.T @ case.body1.inertia @ e.A + e.B.T @ case.body2.inertia @ e.B
         + case.m * (R @ R * np.eye(3) - np.outer(R, R)))
    A, B, C = np.diag(I)
    w_p = -1.5 * RATE**2 / case.Omega * (C - (A + B) / 2) / C * np.cos(TILT)

    h = np.array(gg.normal(TILT))
    e1 = np.array([1.0, 0.0, 0.0])
    e2 = np.cross(h, e1)
    s = r.spin_axis
    psi = np.unwrap(np.arctan2(s @ e2, s @ e1))
    dpsi = psi - psi[0]
    hours = r.t / 3600.0
    fit = np.polyfit(r.t, psi, 1)[0]
    J = r.jacobi
    print(f"averaged rate {w_p:.4e} rad/s, measured {fit:.4e} rad/s ({(fit / w_p - 1) * 100:+.2f} %), "
          f"{dpsi[-1]:.3f} rad in {HOURS:g} h; Jacobi integral kept to {np.abs(J - J[0]).max() / abs(J[0]):.1e}")

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax1.plot(hours, np.degrees(dpsi), lw=1.2, label="nonlinear model")
    ax1.plot(hours, np.degrees(w_p * r.t), "k--", lw=1.0, label=r"averaged rate $\omega_p t$")
    ax1.set_xlabel("time [h]")
    ax1.set_ylabel("azimuth of H about the orbit normal [deg]")
    ax1.set_title(f"fig3 at 400 km, tilt {np.degrees(TILT):g}°: precession")
    ax1.legend()
    ax1.grid(alpha=0.3)
    # it turns about ĥ at a (nearly) constant angle: the angle between H and ĥ, less the tilt
    theta = np.degrees(np.arccos(np.clip(s @ h, -1.0, 1.0))) - np.degrees(TILT)
    ax2.plot(hours, theta, lw=1.0)
    ax2.set_xlabel("time [h]")
    ax2.set_ylabel("angle of H from ĥ, less the tilt [deg]")
    ax2.set_title("nutation: the ripple at twice the orbit rate")
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}", file=sys.stderr)


if __name__ == "__main__":
    main(*sys.argv[1:2])
