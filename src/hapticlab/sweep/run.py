"""Run a sweep locally, chunk by chunk, through the batch engine; stream the table.

The chunks are run by :func:`hapticlab.sweep.points.run_points` (locally here, or as Dask
tasks by :mod:`hapticlab.sweep.dist`). Each run's controller is built as it is
enumerated, from the parts its axis values change
(:class:`hapticlab.sweep.build.RunBuilder`: the same values and errors as
:func:`hapticlab.scenario.scenario_from_dict`), and put in the buffer of its group: runs
that share the kernel (the architecture and its packed layout), the period, the number of
environment objects, the operator and the ``[simulation]`` table, which is what one call
of :func:`hapticlab.engine.batch.simulate_batch` needs in common. A buffer that holds
``chunk_size`` runs is run as one batch at once, the rest at the end, so at most
``chunk_size`` runs per group are in memory, with their positions only (``chunk_size``
times the ticks per run float64 values), whatever the run count. Each chunk's metrics
(:mod:`hapticlab.sweep.metrics`) become rows of a :class:`pandas.DataFrame` (index
``run``, the run's number in the enumeration order of
:meth:`hapticlab.sweep.spec.SweepSpec.points`; columns: the field paths, then the
metrics), appended to the output file as soon as they are measured (Parquet, or CSV when
the name ends in ``.csv``); an interrupted sweep keeps the chunks already written. The
file's rows come in the order the chunks finish, which interleaves groups; its ``run``
column (the DataFrame's index) gives the enumeration order, and the returned table is
sorted by it.

A sweep whose metrics need whole runs (:func:`hapticlab.sweep.metrics.needs_results`)
runs each chunk in sub-batches that keep every signal, so that at most
:data:`~hapticlab.sweep.metrics.RESULTS_BYTES` of logs are held at once, and adds a
``warnings`` column: compare's warnings of each run, empty when all its figures are valid
measurements. As in every batch run, sensor noise is off (:func:`simulate_batch`); the
actuator's work is integrated only when a metric reads ``actuator_work_J``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from . import metrics
from .points import DEFAULT_CHUNK_SIZE, run_points
from .spec import SweepError, SweepSpec, load_sweep

FORMATS = {".parquet": "parquet", ".pq": "parquet", ".csv": "csv"}


def output_format(path: str | Path) -> str:
    """``"parquet"`` or ``"csv"`` from the file name; a clear error otherwise."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise SweepError(f"--out {str(path)!r}: the file name must end in "
                         f"{', '.join(FORMATS)} (the table's format)")
    return FORMATS[suffix]


class _TableWriter:
    """Appends chunks of rows to a Parquet or CSV file (opened on the first chunk)."""

    def __init__(self, path: Path) -> None:
        self.path, self.kind = Path(path), output_format(path)
        self._parquet = None
        self._schema = None
        self._rows = 0

    def write(self, frame) -> None:
        if self.kind == "csv":
            frame.to_csv(self.path, mode="a" if self._rows else "w", header=not self._rows,
                         index_label="run")
        else:
            import pyarrow as pa
            import pyarrow.parquet as pq

            table = pa.Table.from_pandas(frame, schema=self._schema, preserve_index=True)
            if self._parquet is None:
                self._schema = table.schema
                self._parquet = pq.ParquetWriter(self.path, self._schema)
            self._parquet.write_table(table)
        self._rows += len(frame)

    def close(self) -> None:
        if self._parquet is not None:
            self._parquet.close()
            self._parquet = None


def run_sweep(path_or_spec: str | Path | SweepSpec, chunk_size: int = DEFAULT_CHUNK_SIZE,
              out: str | Path | None = None,
              progress: Callable[[int, int, str], None] | None = None,
              scheduler: str | None = None, workers: int | None = None):
    """Run every run of a sweep and return the table (:class:`pandas.DataFrame`).

    ``path_or_spec``: a sweep file or a :class:`~hapticlab.sweep.spec.SweepSpec`;
    ``chunk_size``: the most runs in one batch (memory: see the module docstring);
    ``out``: also write the table there, chunk by chunk (``.parquet``, ``.pq`` or
    ``.csv``); ``progress(done, total, label)``: called after each chunk with the runs
    done so far; ``scheduler`` (``tcp://HOST:PORT``) or ``workers`` (a local Dask
    cluster of that many worker processes): run the chunks as Dask tasks
    (:mod:`hapticlab.sweep.dist`), with the same results. The rows are in enumeration
    order (index ``run``).
    """
    import pandas as pd

    spec = path_or_spec if isinstance(path_or_spec, SweepSpec) else load_sweep(path_or_spec)
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int | np.integer) or \
            chunk_size < 1:
        raise SweepError(f"chunk_size = {chunk_size!r} is not allowed: must be a whole number "
                         ">= 1")
    if scheduler is not None or workers is not None:
        from .dist import check_target, dask_tables

        check_target(scheduler, workers)
    writer = None if out is None else _TableWriter(Path(out))
    total, done, chunks = spec.n_runs, 0, 0
    frames: list = []
    try:
        if scheduler is None and workers is None:
            tables = run_points(spec, enumerate(spec.points()), chunk_size)
        else:
            tables = dask_tables(spec, chunk_size, scheduler, workers)
        for frame in tables:
            frames.append(frame)
            if writer is not None:
                writer.write(frame)
            done, chunks = done + len(frame), chunks + 1
            if progress is not None:
                progress(done, total, f"chunk {chunks}")
    finally:
        if writer is not None:
            writer.close()
    return pd.concat(frames).sort_index()


def table_warnings(spec: SweepSpec, table) -> list[str]:
    """Sentences for a sweep's summary (``--json``'s ``warnings``): how many runs compare's
    verdict judges unstable (or fail Z-width's growth test), how many of each figure are
    NaN (not measured), how many runs carry warnings, with the first as an example; empty
    when every figure of every run is a valid measurement. First, what is wrong with
    the sweep's scenarios as a whole (:func:`.spec.scenario_warnings`: objects outside
    the travel, a period past the contact's Nyquist rate, too few samples)."""
    from .spec import scenario_warnings

    out, n = scenario_warnings(spec), len(table)
    if "stable" in table.columns:
        bad = int((~table["stable"].astype(bool)).sum())
        if bad:
            out.append(f"{bad} of {n} runs are judged unstable (column stable, compare's "
                       "verdict): their figures describe that oscillation or divergence, not "
                       "the architecture")
    if "zwidth_stable" in table.columns:
        bad = int((~table["zwidth_stable"].astype(bool)).sum())
        if bad:
            out.append(f"{bad} of {n} runs fail Z-width's growth test (column zwidth_stable): "
                       "their other figures describe that growth, not the architecture")
    # an n-joint sweep's figures may each be NaN (ndof_metrics says when)
    measured = spec.metric_columns if spec.articulated else \
        [m for m in spec.metrics if m in metrics.RESULT_METRICS and m != "stable"]
    for name in measured:
        missing = int(table[name].isna().sum())
        if missing:
            out.append(f"{name} could not be measured in {missing} of {n} runs (NaN or "
                       "NA; column warnings says why)")
    if "warnings" in table.columns:
        flagged = table["warnings"] != ""
        if flagged.any():
            first = table.index[flagged.to_numpy()][0]
            out.append(f"{int(flagged.sum())} of {n} runs carry warnings (column warnings); "
                       f"run {first}: {table.at[first, 'warnings']}")
    return out
