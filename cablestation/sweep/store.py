"""A sweep's results on disk: Parquet files, one row per point, resumable, with the sweep and
case files, the units and the versions that computed them in the file's metadata."""

import json
import os
import time
from pathlib import Path

import numpy as np

from ..errors import InputError
from .engines import ENGINES
from .metrics import COLUMN_UNITS, columns
from .spec import SI_UNITS

META_KEY = b"cablestation.sweep"


def versions(engine):
    """Versions of what computed the results."""
    import platform
    from importlib import metadata
    names = ["cablestation", "numpy", "scipy", "pint", "dask", "distributed", "pyarrow", *ENGINES[engine].packages]
    out = {"python": platform.python_version()}
    for n in names:
        try:
            out[n] = metadata.version(n)
        except metadata.PackageNotFoundError:
            out[n] = None
    return out


class ResultStore:
    """The results of one sweep on disk: ``OUT`` when complete and, while running, one Parquet
    file per finished chunk in ``OUT.parts/`` (each written to a temporary name and renamed, so
    a killed run leaves only whole files). :meth:`finish` gathers everything into ``OUT``."""

    def __init__(self, out, sweep, engine):
        self.out = Path(out)
        self.parts = Path(str(out) + ".parts")
        self.sweep = sweep
        self.names = columns(sweep)
        self.fingerprint = sweep.fingerprint(engine)
        units = {p.name: SI_UNITS[p.unit] for p in sweep.parameters}
        self.metadata = {"fingerprint": self.fingerprint, "engine": engine, "sweep_file": sweep.text,
                         "sweep_path": sweep.source, "case_file": sweep.case_text, "scenario": sweep.scenario,
                         "grid": list(sweep.grid), "random": list(sweep.random),
                         "points": sweep.size, "units": {n: units.get(n, COLUMN_UNITS.get(n)) for n in self.names},
                         "versions": versions(engine)}

    def _schema(self):
        import pyarrow as pa
        fields = [pa.field(n, pa.int64() if n == "point" else pa.string() if n == "error" else pa.float64())
                  for n in self.names]
        return pa.schema(fields, metadata={META_KEY: json.dumps(self.metadata)})

    def _table(self, rows):
        import pyarrow as pa
        return pa.Table.from_pylist([{n: r.get(n) for n in self.names} for r in rows], schema=self._schema())

    def _check(self, path):
        """Raise InputError unless the Parquet file at ``path`` holds results of this very sweep."""
        import pyarrow.parquet as pq
        try:
            meta = pq.read_schema(path).metadata or {}
            theirs = json.loads(meta[META_KEY]).get("fingerprint") if META_KEY in meta else None
        except Exception as exc:
            raise InputError(f"--out: cannot read {path} as the results of a sweep ({exc})") from None
        if theirs != self.fingerprint:
            raise InputError(f"--out: {path} holds the results of a different sweep (its sweep file, case, engine "
                             f"or cablestation version differ); give another --out or remove it")

    def _existing(self):
        files = [self.out] if self.out.exists() else []
        if self.parts.is_dir():
            for tmp in self.parts.glob("*.tmp"):
                tmp.unlink()                            # a chunk that a killed run was writing
            files += sorted(self.parts.glob("*.parquet"))
        for f in files:
            self._check(f)
        return files

    def done(self):
        """The ids of the points already computed (in OUT or in OUT.parts/)."""
        import pyarrow.parquet as pq
        ids = set()
        for f in self._existing():
            ids.update(pq.read_table(f, columns=["point"]).column("point").to_pylist())
        return ids

    def write_part(self, rows):
        import pyarrow.parquet as pq
        self.parts.mkdir(parents=True, exist_ok=True)
        name = f"chunk-{min(r['point'] for r in rows):09d}-{os.getpid()}-{time.time_ns()}"
        tmp = self.parts / f"{name}.tmp"
        pq.write_table(self._table(rows), tmp)
        os.replace(tmp, self.parts / f"{name}.parquet")

    def finish(self):
        """Gather OUT and the parts into OUT, one row per point in order of ``point``; returns the
        table. A point found twice (a run killed between writing OUT and removing the parts) is
        kept once."""
        import shutil

        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.parquet as pq
        files = self._existing()
        tables = [pq.read_table(f).cast(self._schema()) for f in files]
        table = pa.concat_tables(tables) if tables else self._table([])
        table = table.take(pc.sort_indices(table, [("point", "ascending")]))
        ids = table.column("point").to_numpy()
        keep = np.r_[True, ids[1:] != ids[:-1]] if len(ids) else np.zeros(0, bool)
        table = table.filter(pa.array(keep)).replace_schema_metadata({META_KEY: json.dumps(self.metadata)})
        tmp = self.out.with_name(self.out.name + ".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, self.out)
        shutil.rmtree(self.parts, ignore_errors=True)
        return table


def read_results(path):
    """A results file as (columns: dict name -> numpy array, metadata: dict). ``error`` is an
    object array with None for the points that succeeded; missing metrics are NaN."""
    import pyarrow.parquet as pq
    table = pq.read_table(path)
    meta = json.loads((table.schema.metadata or {}).get(META_KEY, b"{}"))
    cols = {}
    for name in table.column_names:
        col = table.column(name)
        if name == "error":
            cols[name] = np.array(col.to_pylist(), dtype=object)
        else:
            cols[name] = col.to_numpy(zero_copy_only=False).astype(float if name != "point" else np.int64)
    return cols, meta


