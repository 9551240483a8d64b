"""Parameter sweeps over scenario fields, run through the batch engine.

:mod:`.spec` reads and validates a sweep file and enumerates its runs; :mod:`.metrics`
says what each run measures; :mod:`.run` runs them in chunks and streams the table.
"""

from .spec import SweepSpec, load_sweep, sweep_from_dict

__all__ = ["SweepSpec", "load_sweep", "sweep_from_dict", "run_sweep"]


def __getattr__(name: str):
    if name == "run_sweep":  # the engine, only when asked
        from .run import run_sweep

        return run_sweep
    raise AttributeError(name)
