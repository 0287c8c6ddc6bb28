"""Figures (matplotlib, imported only here): time responses as in Figs 4-5, mode shapes, the
Campbell diagram and the validity map. Each function writes one PNG and returns its path."""

import numpy as np

from . import responses
from .case import Q_NAMES

FT = 0.3048


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"font.size": 10, "axes.grid": True, "grid.alpha": 0.3, "figure.dpi": 110})
    return plt


def time_responses(path, nonlinear, linear_response, equilibrium, title):
    """Distance between the centres, body angles about x and y and z-axis angles from the line
    through the centres, linear against nonlinear (the quantities of the paper's Figs 4-5)."""
    plt = _plt()
    a = responses.paper_quantities(nonlinear, equilibrium)
    b = responses.paper_quantities(linear_response, equilibrium)
    t = nonlinear.t
    deg = np.degrees(1.0)
    fig, axes = plt.subplots(4, 2, figsize=(11, 10.5))
    zoom = t >= t[-1] - 60.0
    for ax, sel, label in ((axes[0, 0], slice(None), "whole run"), (axes[0, 1], zoom, "last 60 s")):
        ax.plot(t[sel], a["distance"][sel], color="C0", lw=1.0, label="nonlinear")
        ax.plot(t[sel], b["distance"][sel], color="C3", lw=1.0, ls="--", label="linear (eq 87)")
        ax.set_ylabel("distance between centres [m]", fontsize=9)
        ax.set_title(f"distance, {label}", fontsize=9)
        sec = ax.secondary_yaxis("right", functions=(lambda m: m / FT, lambda f: f * FT))
        sec.set_ylabel("[ft]", fontsize=9)
    axes[0, 0].legend(loc="lower left", fontsize=8)
    rows = [("phi1", "theta1", "angle about body x"), ("phi2", "theta2", "angle about body y"),
            ("psi1", "psi2", "z angle from the CM line")]
    for r, (k1, k2, what) in enumerate(rows, start=1):
        for c, (key, body) in enumerate(((k1, "station"), (k2, "counterweight"))):
            ax = axes[r, c]
            ax.plot(t, a[key] * deg, color="C0", lw=1.0)
            ax.plot(t, b[key] * deg, color="C3", lw=1.0, ls="--")
            ax.set_ylabel(f"{body} [deg]", fontsize=9)
            ax.set_title(f"{body}: {what}", fontsize=9)
    for ax in axes[3]:
        ax.set_xlabel("time [s]")
    diff = responses.compare(nonlinear, linear_response, equilibrium)
    parts = [f"distance {diff['distance'][0]:.4f} m = {diff['distance'][0] / FT:.4f} ft"]
    parts += [f"{k} {np.degrees(v[0]):.3f} deg" for k, v in diff.items() if k != "distance"]
    fig.suptitle(title)
    fig.text(0.5, 0.005, "max |linear - nonlinear|: " + ", ".join(parts), ha="center", fontsize=8)
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    fig.savefig(path)
    plt.close(fig)
    return path


def mode_shapes(path, lm, rows, title="Mode shapes of the linear model"):
    """One bar chart per oscillatory mode: the q-components of its shape, normalised so the
    largest is +1 (angles and lengths scaled to the same kinetic-energy weight)."""
    plt = _plt()
    modes = lm.modes()
    n = len(rows)
    ncol = 4
    nrow = int(np.ceil(n / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(13, 3.1 * nrow), sharey=True)
    axes = np.atleast_1d(axes).ravel()
    weight = np.sqrt(np.diag(lm.M))
    for k, ax in enumerate(axes):
        if k >= n:
            ax.axis("off")
            continue
        v = modes.shapes[:, k] * weight
        v = v / v[np.argmax(np.abs(v))]
        # Gyroscopic modes are complex: bar = |v| with the sign of its in-phase part; hatched
        # bars move in quadrature (a quarter period apart) with the largest component.
        height = np.abs(v) * np.where(v.real < 0, -1.0, 1.0)
        bars = ax.bar(range(9), height, color=["C0"] * 3 + ["C2"] * 3 + ["C1"] * 3)
        for bar, comp in zip(bars, v, strict=True):
            if abs(comp) > 1e-3 and abs(comp.real) < 0.5 * abs(comp):
                bar.set_hatch("///")
                bar.set_alpha(0.6)
        ax.set_xticks(range(9), Q_NAMES, rotation=60, fontsize=8)
        w, period, text = rows[k]
        ax.set_title(f"mode {k + 1}: {w:.4f} rad/s, T = {period:.1f} s", fontsize=9)
        ax.set_ylim(-1.1, 1.1)
    fig.suptitle(title + " (blue: station angles, green: r, orange: counterweight angles; bars scaled by "
                 "sqrt(M_ii); hatched: in quadrature)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def campbell(path, result, nominal=None, title="Campbell diagram"):
    """Modal frequencies against spin rate; unstable ranges shaded, the nominal rate marked."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5.5))
    W = result.spin_rates
    for j in range(result.frequencies.shape[1]):
        ax.plot(W, result.frequencies[:, j], ".-", ms=3, lw=1)
    ax.plot(W, W, "k:", lw=0.8, label="frequency = spin rate")
    if result.unstable.any():
        for i in np.flatnonzero(result.unstable):
            lo = W[max(i - 1, 0)] if i > 0 else W[i]
            hi = W[min(i + 1, len(W) - 1)]
            ax.axvspan((lo + W[i]) / 2, (W[i] + hi) / 2, color="red", alpha=0.15, lw=0)
        ax.plot([], [], color="red", alpha=0.3, lw=8, label="unstable (Re λ > 0)")
    if result.failed:
        solved = W[np.isfinite(result.separation)]
        lo = solved.max() if len(solved) else W.min()
        ax.axvspan(lo, W.max(), color="grey", alpha=0.3, lw=0, label="no equilibrium (centrifugal limit)")
    ok = np.isfinite(result.frequencies)
    if ok.any():
        mid = result.frequencies[: max(1, len(W) // 2)]
        top = 3 * np.nanmax(mid) if np.isfinite(mid).any() else np.nanmax(result.frequencies)
        ax.set_ylim(0, min(np.nanmax(result.frequencies) * 1.05, top))
    if nominal is not None:
        ax.axvline(nominal, color="C3", ls="--", lw=1, label=f"nominal Ω = {nominal:.4f} rad/s")
    ax.set_xlabel("spin rate Ω [rad/s]")
    ax.set_ylabel("modal frequency [rad/s]")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def validity(path, vm, title="Where the linear model holds"):
    """Relative error of the linear model against the perturbation size, angular and radial."""
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 5))
    ax1.loglog(np.degrees(vm.angular_amplitude), vm.angular_error, "o-", label="body angles")
    ax1.axvspan(1, 2, color="C2", alpha=0.15, label="paper's guess: 1-2 deg")
    ax1.axhline(0.1, color="k", ls=":", lw=0.8, label="10 % error")
    ax1.set_xlabel("largest body angle reached (nonlinear) [deg]")
    ax1.set_ylabel("max |linear - nonlinear| / max excursion")
    ax1.set_title("angular: Case I rates scaled, R starts at R_e")
    ax1.legend(fontsize=8)
    f = vm.radial_fraction
    order = np.argsort(f)
    ax2.plot(100 * f[order], vm.radial_distance_error[order], "o-", label="distance")
    ax2.plot(100 * f[order], vm.radial_angle_error[order], "s-", label="body angles")
    for name, (fm, d, _a) in vm.marks.items():
        ax2.plot([100 * fm], [d], "k*", ms=12)
        ax2.annotate(name.replace("case", "Case "), (100 * fm, d), textcoords="offset points", xytext=(6, 6))
    ax2.axvspan(-10, 10, color="C2", alpha=0.15, label="paper's guess: 10 % of stretch")
    ax2.axhline(0.1, color="k", ls=":", lw=0.8)
    ax2.set_yscale("log")
    ax2.set_xlabel(f"initial R - R_e [% of the equilibrium stretch {vm.stretch:.3f} m = {vm.stretch / FT:.2f} ft]")
    ax2.set_ylabel("max |linear - nonlinear| / max excursion")
    ax2.set_title("radial: separation offset, Case I rates kept")
    ax2.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
