"""Sweep benchmark: a Case I response sweep (2,000 points by default) on 1, 2, 4, ... all local
cores, against the same points run one after another in this process.

    python benchmarks/bench_sweep.py [--points N] [--blocks B]

Each point is a full Case I design point: equilibrium, modes, the nonlinear response over
300 s at rtol 1e-10 (outputs every 0.1 s) and the linear one, from initial rates drawn at
random about Case I's (Monte Carlo). Prints the points per second on each number of workers,
the parallel efficiency (rate on n workers / (n x the rate on one)) and Dask's overhead per
point: the sweep on one worker against the same points computed in this process by the same
function. The machine is shared, so its load drifts: the points are split into B blocks (a
Monte Carlo sweep each, seeds 1..B) and every block is run in turn in this process and on
each cluster, so that all are timed under the same conditions; the clusters are started
once, before (start-up is timed apart and not in the rates). ``--points`` runs fewer points
(a quick check; the docs' figures are the 2,000).

First it prints what a point costs against the nonlinear integration it cannot avoid: for
``--ratio-points`` points (default 20), the median of each point's time (run_chunk: equilibrium,
modes, both responses, metrics) over the time of a warm nonlinear run of the same design,
scenario and t_end (``Station.simulate``, its equilibrium solved before the clock starts);
target <= 2.5. ``--ratio-only`` stops there.

Like dask's worker processes (distributed's ``pre-spawn-environ``), this process runs numpy
with one BLAS thread, so that the in-process figures are comparable to the workers'.
"""

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from cablestation import Station, sweep  # noqa: E402

SWEEP = """
case = "fig3"
scenario = "case1"
[units]
angle = "deg"
[random]
n = {n}
seed = {seed}
"scenario.rates[1]" = {{ normal = [0.1, 0.02] }}
"scenario.rates[2]" = {{ normal = [0.1, 0.02] }}
"scenario.rates[7]" = {{ normal = [-0.1, 0.02] }}
"""


def point_ratio(s, n):
    """Median over n points of (the point's time) / (a warm nonlinear run of its design), with
    the medians of both times [s]."""
    ids, values = s.points()
    sweep.run_chunk(s, ids[:1], values[:1])              # compiled code and caches loaded
    point, run, ratio = [], [], []
    for k in range(min(n, len(ids))):
        row = sweep.run_chunk(s, ids[k:k + 1], values[k:k + 1])[0]
        if row["error"] is not None:
            raise SystemExit(f"point {k} failed: {row['error']}")
        case, _ = s.design(values[k])
        st = Station(case)
        st.simulate(s.scenario, t_end=s.t_end, dt=s.dt, rtol=s.rtol)       # warm: equilibrium and code
        t0 = time.perf_counter()
        st.simulate(s.scenario, t_end=s.t_end, dt=s.dt, rtol=s.rtol)
        run.append(time.perf_counter() - t0)
        point.append(row["seconds"])
        ratio.append(point[-1] / run[-1])
    return statistics.median(ratio), statistics.median(point), statistics.median(run)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=2000, help="number of points (default 2000)")
    ap.add_argument("--blocks", type=int, default=10, help="blocks the runs are interleaved in (default 10)")
    ap.add_argument("--ratio-points", type=int, default=20, help="points timed for the ratio (default 20)")
    ap.add_argument("--ratio-only", action="store_true", help="print the point-to-integration ratio only")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        path = Path(tmp) / "ratio.toml"
        path.write_text(SWEEP.format(n=max(1, args.ratio_points), seed=0))
        ratio, point, run = point_ratio(sweep.load_sweep(path), args.ratio_points)
    print(f"a point against its nonlinear run (Case I, 300 s, median of {args.ratio_points}): "
          f"point {point * 1e3:.1f} ms, "
          f"warm nonlinear run {run * 1e3:.1f} ms, ratio {ratio:.2f}   (target <= 2.5)", flush=True)
    if args.ratio_only:
        return
    from dask.distributed import LocalCluster

    cores = os.cpu_count() or 1
    counts = sorted({min(2 ** k, cores) for k in range(int(math.log2(cores)) + 1)} | {cores})
    blocks = max(1, min(args.blocks, args.points))
    sizes = [args.points // blocks + (b < args.points % blocks) for b in range(blocks)]
    print(f"cablestation sweep benchmark: {args.points} Case I points (300 s, rtol 1e-10, outputs every 0.1 s) "
          f"in {blocks} interleaved blocks; {cores} cores, load average {os.getloadavg()[0]:.2f} at start", flush=True)
    clusters, startup = {}, {}
    serial = inside_serial = 0.0
    wall = dict.fromkeys(counts, 0.0)
    inside = dict.fromkeys(counts, 0.0)
    failed = dict.fromkeys(["serial", *counts], 0)
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        try:
            for n in counts:
                t0 = time.perf_counter()
                clusters[n] = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0")
                startup[n] = time.perf_counter() - t0
            for b, size in enumerate(sizes, start=1):
                path = Path(tmp) / f"block{b}.toml"
                path.write_text(SWEEP.format(n=size, seed=b))
                s = sweep.load_sweep(path)
                ids, values = s.points()
                t0 = time.perf_counter()
                rows = sweep.run_chunk(s, ids, values)
                serial += time.perf_counter() - t0
                inside_serial += sum(r["seconds"] for r in rows)
                failed["serial"] += sum(r["error"] is not None for r in rows)
                line = [f"    block {b}/{blocks}, {size} points: in one process {time.perf_counter() - t0:.1f} s"]
                for n in counts:
                    out = Path(tmp) / f"block{b}_w{n}.parquet"
                    t0 = time.perf_counter()
                    run = sweep.run(s, out, scheduler=clusters[n].scheduler_address, quiet=True)
                    wall[n] += time.perf_counter() - t0
                    line.append(f"{n} worker{'s' if n > 1 else ''} {time.perf_counter() - t0:.1f} s")
                    inside[n] += float(sweep.read_results(out)[0]["seconds"].sum())
                    failed[n] += run.failed
                print(", ".join(line) + f" (load average {os.getloadavg()[0]:.2f})", flush=True)
        finally:
            for c in clusters.values():
                c.close()
    N = args.points
    print(f"  one process, no Dask: {serial:8.1f} s  {N / serial:6.2f} points/s  "
          f"({serial / N * 1e3:.1f} ms per point; {failed['serial']} failed)")
    rate = {n: N / wall[n] for n in counts}
    for n in counts:
        print(f"  {n} worker{'s' if n > 1 else ' '}:            {wall[n]:8.1f} s  {rate[n]:6.2f} points/s  efficiency "
              f"{100 * rate[n] / (n * rate[1]):5.1f} %  (cluster start {startup[n]:.1f} s; a point's own time "
              f"{inside[n] / N * 1e3:.1f} ms; {failed[n]} failed)")
    print(f"  Dask overhead per point, 1 worker against one process: {(wall[1] - serial) / N * 1e3:+.2f} ms = "
          f"{100 * (wall[1] - serial) / serial:+.2f} %   (target <= 5 %)")
    print(f"    of which outside the points (scheduling, transfer, Parquet): {(wall[1] - inside[1]) / N * 1e3:+.2f} ms "
          f"= {100 * (wall[1] - inside[1]) / serial:+.2f} %; the points themselves took "
          f"{100 * (inside[1] - inside_serial) / inside_serial:+.2f} % longer in the worker")
    print(f"  parallel efficiency on all {cores} cores: {100 * rate[cores] / (cores * rate[1]):.1f} %   "
          f"(target >= 70 %); load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
