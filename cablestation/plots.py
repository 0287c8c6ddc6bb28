"""Figures (matplotlib, imported only here): time responses as in Figs 4-5, mode shapes, the
Campbell diagram and the validity map. Each function writes one image and returns its path."""

from pathlib import Path

import numpy as np

from . import report, responses
from .case import Q_NAMES
from .errors import InputError


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"font.size": 10, "axes.grid": True, "grid.alpha": 0.3, "figure.dpi": 110})
    return plt


def check_path(path, option="--plot"):
    """Refuse, before any work, a figure path matplotlib cannot write: returns ``path``.

    Raises InputError naming ``option`` if matplotlib is missing or the file's suffix is not an
    image format it writes (the folder is the caller's to check).
    """
    try:
        from matplotlib.backend_bases import FigureCanvasBase
    except ImportError:
        raise InputError(f"{option}: needs matplotlib: pip install 'cablestation[plot]'") from None
    formats = FigureCanvasBase.get_supported_filetypes()
    suffix = Path(path).suffix.lstrip(".").lower()
    if suffix not in formats:
        raise InputError(f"{option}: cannot tell the image format of {str(path)!r} from its suffix; "
                         f"use one of {', '.join('.' + f for f in sorted(formats))}")
    return path


def slack_share(r):
    """The share of a response's samples in which at least one cable is slack [-]."""
    return float(np.mean(np.any(r.tensions == 0, axis=1)))


def _slack_spans(t, tensions):
    """(start, end) times of the intervals in which at least one cable carries no tension."""
    slack = np.any(tensions <= 0.0, axis=1)
    edges = np.flatnonzero(np.diff(np.r_[False, slack, False].astype(int)))
    return [(t[i], t[min(j, len(t) - 1)]) for i, j in zip(edges[::2], edges[1::2], strict=True)]


def time_responses(path, nonlinear, linear_response, equilibrium, title, case=None):
    """The quantities of the paper's Figs 4-5, linear against nonlinear, with their differences.

    Rows: the distance between the centres as R − R_e (in the length unit ``case`` declares,
    else m, or mm while it stays under 1 m) and the linear − nonlinear difference; the body
    angles about x and about y; the z angles (phi3, theta3) measured from the line through the
    centres; the cable tensions (slack intervals shaded) and the angle differences. Station on
    the left, counterweight on the right.
    """
    plt = _plt()
    a = responses.paper_quantities(nonlinear, equilibrium)
    b = responses.paper_quantities(linear_response, equilibrium)
    t = nonlinear.t
    deg = np.degrees(1.0)
    Re = equilibrium.separation
    fig, axes = plt.subplots(5, 2, figsize=(11, 13), sharex=True)
    dist_nl, dist_li = a["distance"] - Re, b["distance"] - Re
    lname, lfactor = report.display_unit(case, "length")
    big = max(np.abs(dist_nl).max(), np.abs(dist_li).max()) >= lfactor
    scale, unit = (1.0 / lfactor, lname) if big or lname != "m" else (1e3, "mm")
    spans = _slack_spans(t, nonlinear.tensions) if nonlinear.tensions is not None else []
    for ax in axes.ravel():
        for lo, hi in spans:
            ax.axvspan(lo, hi, color="0.85", lw=0, zorder=0)
    nl_style = {"color": "C0", "lw": 1.0}
    li_style = {"color": "C3", "lw": 1.0, "ls": "--"}
    ax = axes[0, 0]
    ax.plot(t, dist_nl * scale, **nl_style)
    ax.plot(t, dist_li * scale, **li_style)
    ax.set_ylabel(f"R − R_e [{unit}]")
    ax.set_title(f"distance between the centres minus R_e = {report.quantity(Re, 'length', case)}", fontsize=9)
    ax = axes[0, 1]
    ax.plot(t, (dist_li - dist_nl) * scale, color="k", lw=0.9)
    ax.set_ylabel(f"linear − nonlinear [{unit}]")
    ax.set_title("distance: linear − nonlinear", fontsize=9)
    rows = [("phi1", "theta1", "angle about body x"), ("phi2", "theta2", "angle about body y"),
            ("phi3", "theta3", "angle about body z from the line through the centres")]
    for r, (k1, k2, what) in enumerate(rows, start=1):
        for c, (key, body) in enumerate(((k1, "station"), (k2, "counterweight"))):
            ax = axes[r, c]
            ax.plot(t, a[key] * deg, **nl_style)
            ax.plot(t, b[key] * deg, **li_style)
            ax.set_ylabel(f"{key} [deg]")
            ax.set_title(f"{body}: {what}", fontsize=9)
    ax = axes[4, 0]
    if nonlinear.tensions is not None:
        ax.plot(t, linear_response.tensions[:, 0] / 1e3, color="k", lw=0.7, ls="--", zorder=2)
        for k in range(nonlinear.tensions.shape[1]):
            ax.plot(t, nonlinear.tensions[:, k] / 1e3, lw=0.8, color=f"C{k % 10}", alpha=0.7, zorder=3)
        ax.set_title("cable tensions: nonlinear, a colour per cable; linear cable 1 black dashed", fontsize=9)
    else:
        ax.set_title("cable tensions: not recorded", fontsize=9)
    ax.set_ylabel("tension [kN]")
    ax = axes[4, 1]
    for j, key in enumerate(responses.PAPER_QUANTITIES[1:]):
        ax.plot(t, (b[key] - a[key]) * deg, lw=0.8, color=f"C{j}", label=key)
    ax.set_ylabel("linear − nonlinear [deg]")
    ax.set_title("angles: linear − nonlinear", fontsize=9)
    ax.legend(fontsize=7, ncol=6, loc="upper center", bbox_to_anchor=(0.5, -0.28), frameon=False)
    for ax in axes[4]:
        ax.set_xlabel("time [s]")
    handles = [plt.Line2D([], [], **nl_style), plt.Line2D([], [], **li_style)]
    labels = ["nonlinear (eqs 1-15)", "linear (eq 87)"]
    if spans:
        handles.append(plt.Rectangle((0, 0), 1, 1, color="0.85"))
        labels.append("a cable slack")
    fig.legend(handles, labels, loc="upper center", ncol=len(labels), bbox_to_anchor=(0.5, 0.965), frameon=False)
    diff = responses.compare(nonlinear, linear_response, equilibrium)
    parts = [f"distance {report.quantity(diff['distance'][0], 'length', case, 3)}"]
    parts += [f"{k} {report.number(v[0], 3)} rad ({report.number(np.degrees(v[0]), 3)} deg)"
              for k, v in diff.items() if k != "distance"]
    fig.suptitle(title)
    fig.text(0.5, 0.003, "max |linear − nonlinear|: " + ", ".join(parts[:4]) + ",\n" + ", ".join(parts[4:]),
             ha="center", fontsize=8)
    fig.tight_layout(rect=(0, 0.025, 1, 0.955))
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
        if k % ncol == 0:
            ax.set_ylabel("√M_ii · q_i, largest = 1 [-]", fontsize=9)
        if k >= n - ncol:
            ax.set_xlabel("coordinate of q (rad; r in m)", fontsize=8)
    fig.suptitle(title + " (blue: station angles, green: r, orange: counterweight angles; bars scaled by "
                 "sqrt(M_ii); hatched: in quadrature)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def campbell(path, sweep, nominal=None, title="Campbell diagram", log=False):
    """The Campbell diagram of a :class:`~cablestation.studies.SpinSweep`: each mode followed by
    its shape and named in the legend; true crossings marked x, avoided ones circled with their
    gap [rad/s]; unstable ranges shaded; spin rates beyond the centrifugal
    limit and those where the solver failed marked apart; the nominal rate marked."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(13, 6))
    W = sweep.spin_rates
    ax.plot(W, np.abs(W), color="0.6", ls=(0, (1, 3)), lw=0.8, zorder=1, label="frequency = spin rate")
    for j in range(sweep.frequencies.shape[1]):
        if np.isfinite(sweep.frequencies[:, j]).any():
            ax.plot(W, sweep.frequencies[:, j], ".-", ms=3, lw=1.2, zorder=2,
                    label=f"{j + 1}: {sweep.names[j]}")
    if sweep.unstable.any():
        for i in np.flatnonzero(sweep.unstable):
            lo = W[max(i - 1, 0)] if i > 0 else W[i]
            hi = W[min(i + 1, len(W) - 1)]
            ax.axvspan((lo + W[i]) / 2, (W[i] + hi) / 2, color="red", alpha=0.15, lw=0)
        ax.plot([], [], color="red", alpha=0.3, lw=8, label="unstable (Re λ > 0)")
    if sweep.no_equilibrium:
        ax.axvspan(min(sweep.no_equilibrium), max(sweep.no_equilibrium), color="grey", alpha=0.3, lw=0,
                   label="no equilibrium (beyond the centrifugal limit)")
    for k, Om in enumerate(sweep.solver_failed):
        ax.axvline(Om, color="k", ls="-.", lw=0.8, label="solver failed" if k == 0 else None)
    for k, c in enumerate(sweep.crossings):
        ax.plot([c.Omega], [np.interp(c.Omega, W[np.argsort(W)], sweep.frequencies[np.argsort(W), c.j])], "x",
                color="k", ms=6, mew=1.2, zorder=4, label="true crossing (the shapes pass through)" if k == 0 else None)
    for k, c in enumerate(sweep.avoided):
        w = np.interp(c.Omega, W[np.argsort(W)], 0.5 * (sweep.frequencies[np.argsort(W), c.j]
                                                       + sweep.frequencies[np.argsort(W), c.k]))
        ax.plot([c.Omega], [w], "o", mfc="none", color="k", ms=11, mew=1.2, zorder=4,
                label="avoided crossing (the shapes exchange)" if k == 0 else None)
        ax.annotate(f"gap {c.gap:.2g}", (c.Omega, w), textcoords="offset points", xytext=(8, -12), fontsize=7)
    if nominal is not None:
        ax.axvline(nominal, color="C3", ls="--", lw=1, label=f"nominal Ω = {nominal:.4g} rad/s")
    finite = sweep.frequencies[np.isfinite(sweep.frequencies)]
    if log:
        ax.set_yscale("log")
    elif finite.size:
        ax.set_ylim(0, 1.05 * finite.max())
    ax.set_xlabel("spin rate Ω [rad/s]")
    ax.set_ylabel("modal frequency [rad/s]")
    ax.set_title(title)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def validity(path, vm, title="Where the linear model holds", case=None):
    """Relative error of the linear model against the perturbation size, angular and radial;
    lengths in SI and in the units ``case`` declares, scenarios named as in the case."""
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 5))
    ax1.loglog(np.degrees(vm.angular_amplitude), vm.angular_error, "o-", label="body angles")
    ax1.axvspan(1, 2, color="C2", alpha=0.15, label="paper's guess: 1-2 deg")
    ax1.axhline(0.1, color="k", ls=":", lw=0.8, label="10 % error")
    ax1.set_xlabel("largest body angle reached (nonlinear) [deg]")
    ax1.set_ylabel("max |linear - nonlinear| / max excursion")
    ax1.set_title(f"angular: the rates of {vm.scenario!r} scaled, R starts at R_e", fontsize=10)
    ax1.legend(fontsize=8)
    f = vm.radial_fraction
    order = np.argsort(f)
    ax2.plot(100 * f[order], vm.radial_distance_error[order], "o-", label="distance")
    ax2.plot(100 * f[order], vm.radial_angle_error[order], "s-", label="body angles")
    for name, (fm, d, _a) in vm.marks.items():
        ax2.plot([100 * fm], [d], "k*", ms=12)
        ax2.annotate(name, (100 * fm, d), textcoords="offset points", xytext=(6, 6))
    ax2.axvspan(-10, 10, color="C2", alpha=0.15, label="paper's guess: 10 % of stretch")
    ax2.axhline(0.1, color="k", ls=":", lw=0.8)
    ax2.set_yscale("log")
    ax2.set_xlabel(f"initial R - R_e [% of the equilibrium stretch {report.quantity(vm.stretch, 'length', case, 4)}]")
    ax2.set_ylabel("max |linear - nonlinear| / max excursion")
    ax2.set_title(f"radial: separation offset, the rates of {vm.scenario!r} kept", fontsize=10)
    ax2.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def sweep_map(path, x, y, metric, failed, ratio, title="", labels=None, grid=True):
    """A metric over one or two swept parameters, invalid points and the centrifugal limit marked.

    ``x``, ``y`` are (name, values (n,)) with y None for a line; ``metric`` (name, values (n,));
    ``failed`` (n,) bool, the points with an error; ``ratio`` (n,) = |Ω| / the point's
    centrifugal limit (NaN where unknown), whose level 1 is drawn as the limit. Points that
    share a cell (Monte Carlo draws on top of a grid) are averaged. ``labels`` maps names to
    axis labels (with units). With ``grid`` (both axes grid parameters) a heat map, its axes
    evenly spaced by index with ticks at the values; else a scatter plot.
    """
    plt = _plt()
    labels = labels or {}
    (xn, xv), (mn, mv) = x, metric
    good = ~failed & np.isfinite(mv)
    fig, ax = plt.subplots(figsize=(8.5, 5.5))
    if y is None:
        ux = np.unique(xv)
        mean = np.array([np.mean(mv[good & (xv == u)]) if (good & (xv == u)).any() else np.nan for u in ux])
        if len(ux) < len(xv):
            ax.plot(xv[good], mv[good], ".", color="C0", alpha=0.3, ms=4, label="points")
        ax.plot(ux, mean, "o-", color="C0", ms=4, label=mn if len(ux) == len(xv) else f"mean {mn}")
        bad = np.unique(xv[failed])
        if len(bad):
            ax.plot(bad, np.full(len(bad), np.nanmin(mv[good]) if good.any() else 0.0), "x", color="C3", ms=8,
                    mew=2, label=f"invalid or failed ({int(failed.sum())} points)")
        r = np.array([np.nanmean(ratio[xv == u]) if np.isfinite(ratio[xv == u]).any() else np.nan for u in ux])
        for k in np.flatnonzero((r[:-1] - 1) * (r[1:] - 1) <= 0):
            if np.isfinite(r[k]) and np.isfinite(r[k + 1]) and r[k] != r[k + 1]:
                xc = ux[k] + (1 - r[k]) * (ux[k + 1] - ux[k]) / (r[k + 1] - r[k])
                ax.axvline(xc, color="k", ls="--", lw=1, label="centrifugal limit")
                break
        ax.set_xlabel(labels.get(xn, xn))
        ax.set_ylabel(labels.get(mn, mn))
        ax.legend(fontsize=8)
    else:
        yn, yv = y
        ux, uy = np.unique(xv), np.unique(yv)
        ix, iy = np.searchsorted(ux, xv), np.searchsorted(uy, yv)
        if grid:
            Z = np.full((len(uy), len(ux)), np.nan)
            R = np.full_like(Z, np.nan)
            all_failed = np.zeros_like(Z, bool)
            some_failed = np.zeros_like(Z, bool)
            for j in range(len(uy)):
                for i in range(len(ux)):
                    cell = (ix == i) & (iy == j)
                    if (cell & good).any():
                        Z[j, i] = np.mean(mv[cell & good])
                    if np.isfinite(ratio[cell]).any():
                        R[j, i] = np.nanmean(ratio[cell])
                    all_failed[j, i] = cell.any() and failed[cell].all()
                    some_failed[j, i] = failed[cell].any() and not all_failed[j, i]
            norm = _norm(plt, Z)
            mesh = ax.pcolormesh(np.arange(len(ux) + 1) - 0.5, np.arange(len(uy) + 1) - 0.5, Z, norm=norm,
                                 cmap="viridis", shading="flat")
            fig.colorbar(mesh, ax=ax, label=labels.get(mn, mn) + (" (mean per cell)" if len(xv) > Z.size else ""))
            jj, ii = np.nonzero(all_failed)
            if len(ii):
                ax.plot(ii, jj, "x", color="C3", ms=9, mew=2, label=f"invalid or failed ({int(failed.sum())} points)")
            jj, ii = np.nonzero(some_failed)
            if len(ii):
                ax.plot(ii, jj, "x", color="C3", ms=5, mew=1, label="some draws invalid or failed")
            if np.isfinite(R).sum() >= 4 and np.nanmin(R) < 1 < np.nanmax(R) and min(R.shape) >= 2:
                ax.contour(np.arange(len(ux)), np.arange(len(uy)), R, levels=[1.0], colors="k", linestyles="--")
                ax.plot([], [], "k--", label="centrifugal limit")
            ax.set_xticks(range(len(ux)), [f"{u:.4g}" for u in ux], rotation=45 if len(ux) > 8 else 0, fontsize=8)
            ax.set_yticks(range(len(uy)), [f"{u:.4g}" for u in uy], fontsize=8)
        else:                                   # continuous (Monte Carlo) axes: a scatter plot
            sc = ax.scatter(xv[good], yv[good], c=mv[good], s=12, cmap="viridis",
                            norm=_norm(plt, mv[good]))
            fig.colorbar(sc, ax=ax, label=labels.get(mn, mn))
            if failed.any():
                ax.plot(xv[failed], yv[failed], "x", color="C3", ms=6, label=f"invalid or failed ({int(failed.sum())})")
            fin = np.isfinite(ratio)
            if fin.sum() >= 3 and np.nanmin(ratio) < 1 < np.nanmax(ratio):
                ax.tricontour(xv[fin], yv[fin], ratio[fin], levels=[1.0], colors="k", linestyles="--")
                ax.plot([], [], "k--", label="centrifugal limit")
        ax.set_xlabel(labels.get(xn, xn))
        ax.set_ylabel(labels.get(yn, yn))
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="upper left", framealpha=0.8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _norm(plt, values):
    """A logarithmic colour scale for positive values spanning more than three decades."""
    from matplotlib.colors import LogNorm
    v = np.asarray(values)[np.isfinite(values)]
    if v.size and v.min() > 0 and v.max() / v.min() > 1e3:
        return LogNorm(v.min(), v.max())
    return None


def _attitudes(Y):
    """Each body's tilt about its x and y axes (from the spin axis seen in body axes, A ẑ) and
    its angle about z from the line through the centres (from R in body axes), [rad], dict of
    (n,): unlike q, these do not mix as the whole system turns about the spin axis."""
    from .rotations import quat_to_A

    R = Y[:, 7:10]
    out = {}
    for name, sl in (("1", slice(0, 4)), ("2", slice(13, 17))):
        A = quat_to_A(Y[:, sl])
        z = A[:, :, 2]
        r = np.einsum("nij,nj->ni", A, R)
        out[f"tilt_x{name}"] = np.arcsin(np.clip(z[:, 1], -1, 1))
        out[f"tilt_y{name}"] = -np.arcsin(np.clip(z[:, 0], -1, 1))
        out[f"psi{name}"] = -np.arctan2(r[:, 1], r[:, 0])
    return out


def _azimuth(r):
    """Azimuth of R in the spin frame [deg], unwrapped."""
    R = r.states[:, 7:10]
    return np.degrees(np.unwrap(np.arctan2(R[:, 1], R[:, 0])))


def deployment(path, r, equilibrium, title="Deployment: paying out the cables", case=None):
    """A winch run (docs/winches.md): the separation with the cables' unstretched lengths, the
    tensions, the bodies' tilts and angles from the line through the centres, the spin-frame
    drift of R, and the energy against the winches' work."""
    plt = _plt()
    t = r.t
    deg = np.degrees(1.0)
    a = _attitudes(r.states)
    fig, axes = plt.subplots(3, 2, figsize=(11, 10), sharex=True)
    ax = axes[0, 0]
    lname, lfactor = report.display_unit(case, "length")
    ax.plot(t, r.separation / lfactor, color="C0", lw=1.0, label="separation |R|")
    ax.plot(t, r.l0[:, 0] / lfactor, color="C1", lw=1.0, ls="--", label="unstretched length l0 (cable 1)")
    ax.set_ylabel(f"[{lname}]")
    ax.set_title("distance between the centres and the cables' l0", fontsize=9)
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    for k in range(r.tensions.shape[1]):
        ax.plot(t, r.tensions[:, k] / 1e3, lw=0.7, color=f"C{k}", alpha=0.8, label=f"cable {k + 1}")
    ax.set_ylabel("tension [kN]")
    ax.set_title(f"cable tensions (0: slack; {slack_share(r):.0%} of the samples have a cable slack)", fontsize=9)
    ax.legend(fontsize=7, ncol=4)
    for c, (n, body) in enumerate((("1", "station"), ("2", "counterweight"))):
        ax = axes[1, c]
        for j, (key, label) in enumerate(((f"tilt_x{n}", "tilt x"), (f"tilt_y{n}", "tilt y"),
                                          (f"psi{n}", "about z, from the line of centres"))):
            ax.plot(t, a[key] * deg, lw=0.8, color=f"C{j}", label=label)
        ax.set_ylabel("[deg]")
        ax.set_title(f"{body}: attitude against the spin axis and the line of centres", fontsize=9)
        ax.legend(fontsize=7, ncol=3)
    ax = axes[2, 0]
    ax.plot(t, _azimuth(r), color="C2", lw=1.0)
    ax.set_ylabel("azimuth of R [deg]")
    ax.set_title("spin-frame drift: paying out slows the spin (H is kept)", fontsize=9)
    ax = axes[2, 1]
    P = r.winch_power
    work = np.r_[0.0, np.cumsum(0.5 * (P[1:] + P[:-1]) * np.diff(t))]
    ax.plot(t, (r.energy - r.energy[0]) / 1e3, color="C0", lw=1.2, label="E(t) − E(0)")
    ax.plot(t, work / 1e3, color="C3", lw=1.0, ls="--", label="∫ winch power dt (trapezoid)")
    ax.set_ylabel("[kJ]")
    ax.set_title("energy: the winches' work (docs/winches.md)", fontsize=9)
    ax.legend(fontsize=8)
    return _save_time_figure(fig, axes[2], title, path)


def _save_time_figure(fig, bottom_row, title, path):
    """Label the bottom row's time axes, title the figure, write it to ``path`` and close it."""
    for ax in bottom_row:
        ax.set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    fig.savefig(path)
    _plt().close(fig)
    return path


def cut(path, r, equilibrium, Omega, after, t_cut, cable, title="A cable breaks", case=None):
    """A cut run: the tensions (the remaining cables' peak marked, the post-cut equilibrium's
    tensions dashed), the body tilts with the new equilibrium's (dashed), the separation and
    the spin-frame drift against the new steady spin's (after: :func:`studies.after_cut`;
    ``equilibrium`` and ``Omega`` those the run's q are measured from)."""
    from .coords import state_from_q

    plt = _plt()
    t = r.t
    deg = np.degrees(1.0)
    e2 = after.equilibrium
    a = _attitudes(r.states)
    a2 = _attitudes(state_from_q(e2, after.Omega, np.zeros(9), np.zeros(9))[None, :])
    fig, axes = plt.subplots(2, 2, figsize=(11, 8), sharex=True)
    ax = axes[0, 0]
    rest = [k for k in range(r.tensions.shape[1]) if k != cable - 1]
    after_t = t > t_cut
    for k in range(r.tensions.shape[1]):
        ax.plot(t, r.tensions[:, k] / 1e3, lw=0.8, color=f"C{k}", label=f"cable {k + 1}")
    for i, k in enumerate(rest):
        ax.axhline(e2.tensions[i] / 1e3, color=f"C{k}", lw=0.8, ls="--")
    peak = r.tensions[after_t][:, rest].max()
    kp = rest[int(np.argmax(r.tensions[after_t][:, rest].max(axis=0)))]
    tp = t[after_t][int(np.argmax(r.tensions[after_t][:, kp]))]
    before = r.tensions[t <= t_cut][:, rest].max()
    ax.plot([tp], [peak / 1e3], "kv")
    late = "\nat the run's end: a later peak is not seen" if tp >= t[-1] - 0.01 * (t[-1] - t[0]) else ""
    ax.text(0.02, 0.97, f"peak {report.quantity(peak, 'force', case, 4)}, cable {kp + 1}, t = {tp:.4g} s of "
            f"{t[-1]:.4g} s:\n{peak / before:.3g} × the largest before the cut{late}", transform=ax.transAxes,
            va="top", fontsize=8)
    ax.set_ylim(top=1.3 * peak / 1e3)
    ax.set_ylabel("tension [kN]")
    ax.set_title(f"tensions; cable {cable} cut at {t_cut:g} s; dashed: the post-cut equilibrium's", fontsize=9)
    ax.legend(fontsize=7, ncol=4, loc="lower right")
    ax = axes[0, 1]
    for j, (key, name) in enumerate((("tilt_x1", "station x"), ("tilt_y1", "station y"), ("tilt_x2", "counterweight x"),
                                     ("tilt_y2", "counterweight y"))):
        ax.plot(t, a[key] * deg, lw=0.8, color=f"C{j}", label=name)
        ax.axhline(a2[key][0] * deg, color=f"C{j}", lw=0.8, ls="--")
    ax.set_ylabel("[deg]")
    ax.set_title("body tilts about x and y; dashed: the new equilibrium's", fontsize=9)
    ax.legend(fontsize=7, ncol=4)
    ax = axes[1, 0]
    lname, lfactor = report.display_unit(case, "length")
    ax.plot(t, r.separation / lfactor, color="C0", lw=1.0)
    ax.axhline(e2.separation / lfactor, color="C0", lw=0.8, ls="--")
    ax.set_ylabel(f"separation |R| [{lname}]")
    ax.set_title("distance between the centres; dashed: the new equilibrium's", fontsize=9)
    ax = axes[1, 1]
    az = _azimuth(r)
    ax.plot(t, az, color="C2", lw=1.0, label="run")
    drift = np.degrees((after.Omega - Omega) * (t - t_cut)) + az[np.searchsorted(t, t_cut)]
    ax.plot(t, np.where(after_t, drift, np.nan), color="k", lw=0.8, ls="--",
            label=f"steady spin at Ω' = {after.Omega:.6f} rad/s (Ω = {Omega:.6f})")
    ax.set_ylabel("azimuth of R [deg]")
    ax.set_title("spin-frame drift: the new steady spin is slower", fontsize=9)
    ax.legend(fontsize=8)
    return _save_time_figure(fig, axes[1], title, path)


def heavy_cut(path, r, t_cut, cable, title="A cable breaks: heavy cables", case=None):
    """A cut run with heavy cables (docs/cables.md): each surviving cable's lateral deflection
    (the largest distance of a node from its chord, ``r.deflection``) against time, and the
    tensions at both ends of the surviving cables (``r.tensions``, ``r.tensions_b``)."""
    plt = _plt()
    t = r.t
    lname, lfactor = report.display_unit(case, "length")
    rest = [k for k in range(r.deflection.shape[1]) if k != cable - 1]
    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    ax = axes[0]
    for k in rest:
        ax.plot(t, r.deflection[:, k] / lfactor, lw=0.8, color=f"C{k}", label=f"cable {k + 1}")
    ax.axvline(t_cut, color="k", lw=0.6, ls=":")
    ax.set_ylabel(f"lateral deflection [{lname}]")
    ax.set_title(f"the surviving cables' largest distance of a node from the chord; cable {cable} cut at "
                 f"{t_cut:g} s (dotted)", fontsize=9)
    ax.legend(fontsize=8, ncol=len(rest))
    ax = axes[1]
    for k in rest:
        ax.plot(t, r.tensions[:, k] / 1e3, lw=0.8, color=f"C{k}", label=f"cable {k + 1} at body 1")
        ax.plot(t, r.tensions_b[:, k] / 1e3, lw=0.8, color=f"C{k}", ls="--", label=f"cable {k + 1} at body 2")
    ax.axvline(t_cut, color="k", lw=0.6, ls=":")
    ax.set_ylabel("tension [kN]")
    ax.set_title("the surviving cables' tensions at body 1's end (solid) and body 2's (dashed)", fontsize=9)
    ax.legend(fontsize=7, ncol=len(rest))
    return _save_time_figure(fig, [axes[1]], title, path)
