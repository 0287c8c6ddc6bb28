"""The driver: a sweep's points in chunks, as tasks on dask.distributed, each finished chunk
written at once to the result store."""

import contextlib
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import CablestationError, InputError
from .engines import ENGINES, run_chunk
from .progress import Progress
from .store import ResultStore


@dataclass(frozen=True)
class SweepRun:
    """What a run did: ``total`` points in the sweep, ``resumed`` found already computed,
    ``computed`` in this run, ``failed`` (with an error) among all rows of ``out``."""

    out: Path
    total: int
    resumed: int
    computed: int
    failed: int
    seconds: float


def _worker_version():
    from .. import __version__
    return __version__


def _start_client(workers, scheduler):
    """A dask.distributed Client: to ``scheduler`` if given, else to a new local cluster of
    ``workers`` processes (default: one per core), one thread each. Returns (client, cluster)."""
    from dask.distributed import Client, LocalCluster
    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except OSError as exc:
            raise InputError(f"--scheduler: cannot connect to {scheduler}: {exc}") from None
        try:
            client.wait_for_workers(1, timeout=60)
        except TimeoutError:
            client.close()
            raise InputError(f"--scheduler: no worker joined {scheduler} within 60 s "
                             "(start some with: dask worker ADDRESS)") from None
        return client, None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0")
    return Client(cluster), cluster


@contextlib.contextmanager
def pool(workers=None, scheduler=None):
    """A ``map(function, items)`` that runs on dask.distributed (the cluster at ``scheduler``, or
    a new local one of ``workers`` processes), for studies whose runs are independent
    (:func:`cablestation.studies.validity_map`); the results come back in order."""
    if workers is not None and scheduler:
        raise InputError("--workers, --scheduler: give one or the other (the cluster at --scheduler has its own)")
    if workers is not None and workers < 1:
        raise InputError(f"--workers: must be >= 1, got {workers}")
    client, cluster = _start_client(workers, scheduler)
    try:
        yield lambda function, items: client.gather(client.map(function, list(items), pure=False))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run(sweep, out, engine="library", workers=None, scheduler=None, chunk=None, timeout=None, quiet=False,
        stream=None):
    """Run the points of ``sweep`` not yet in ``out`` and gather all of them into ``out``.

    Chunks of points run as tasks on dask.distributed; each finished chunk is written at once
    (see :class:`ResultStore`), so a run that is killed loses only the chunks in flight, and
    the same command started again computes only the missing points. A point that fails is a
    row with its error; a worker that dies is replaced by its nanny and dask reruns its tasks
    elsewhere (a single point that keeps killing workers is recorded as an error).
    """
    stream = stream or sys.stderr
    if engine not in ENGINES:
        raise InputError(f"--engine: expected one of {', '.join(ENGINES)}, got {engine!r}")
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1):
        raise InputError(f"--chunk: must be a whole number >= 1, got {chunk!r}")
    if timeout is not None and not (math.isfinite(timeout) and timeout > 0):
        raise InputError(f"--timeout: must be a finite number of seconds > 0, got {timeout!r}")
    if workers is not None and scheduler:
        raise InputError("--workers, --scheduler: give one or the other (the cluster at --scheduler has its own)")
    if workers is not None and workers < 1:
        raise InputError(f"--workers: must be >= 1, got {workers}")
    start = time.perf_counter()
    store = ResultStore(out, sweep, engine)
    ids, values = sweep.points()
    done = store.done()
    todo = np.flatnonzero(~np.isin(ids, np.fromiter(done, np.int64, len(done))))
    say = (lambda msg: None) if quiet else (lambda msg: print(msg, file=stream, flush=True))
    if done:
        say(f"resuming {out}: {len(done)} of {len(ids)} points already computed, {len(todo)} to go")
    computed = 0
    if len(todo):
        computed = _compute(sweep, store, ids[todo], values[todo], engine, workers, scheduler, chunk, timeout,
                            quiet, stream, say)
    table = store.finish()
    succeeded = table.column("error").null_count
    return SweepRun(out=Path(out), total=len(ids), resumed=len(done), computed=computed,
                    failed=table.num_rows - succeeded, seconds=time.perf_counter() - start)


def _compute(sweep, store, ids, values, engine, workers, scheduler, chunk, timeout, quiet, stream, say):
    from dask.distributed import as_completed
    from distributed.scheduler import KilledWorker

    prepare = ENGINES[engine].prepare
    prepared = prepare(sweep, say) if prepare is not None else None
    client, cluster = _start_client(workers, scheduler)
    progress = Progress(len(ids), stream, enabled=not quiet)
    computed = 0
    try:
        theirs = client.run(_worker_version)
        from .. import __version__
        odd = {w: v for w, v in theirs.items() if v != __version__}
        if odd:
            raise CablestationError(f"the workers must run cablestation {__version__}; found "
                                    + ", ".join(f"{v} on {w}" for w, v in odd.items()))
        threads = sum(w["nthreads"] for w in client.scheduler_info()["workers"].values())
        size = chunk or max(1, min(50, math.ceil(len(ids) / (8 * threads))))
        sweep_f = client.scatter(sweep, broadcast=True)
        prepared_f = client.scatter(prepared, broadcast=True) if prepared is not None else None
        say(f"{len(ids)} points on {threads} worker{'s' if threads != 1 else ''} "
            f"({client.scheduler.address}), {size} per task, engine {engine}")

        def submit(i, j):
            return client.submit(run_chunk, sweep_f, ids[i:j], values[i:j], engine, timeout, prepared_f, pure=False)

        tasks = {}
        for i in range(0, len(ids), size):
            tasks[submit(i, min(i + size, len(ids)))] = (i, min(i + size, len(ids)))
        pending = as_completed(list(tasks))
        for fut in pending:
            i, j = tasks.pop(fut)
            try:
                rows = fut.result()
            except KilledWorker as exc:
                if j - i > 1:                     # find the point that kills workers: one task each
                    for k in range(i, j):
                        new = submit(k, k + 1)
                        tasks[new] = (k, k + 1)
                        pending.add(new)
                    continue
                rows = [{"point": int(ids[i]), **dict(zip(sweep.names, map(float, values[i]), strict=True)),
                         "error": f"the worker computing this point died repeatedly ({exc})"}]
            store.write_part(rows)
            computed += len(rows)
            progress.update(len(rows), sum(r["error"] is not None for r in rows))
    except KeyboardInterrupt:
        progress.close()
        say(f"interrupted: {computed} points saved in {store.parts}; run the same command to resume")
        raise
    else:
        progress.close()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return computed


