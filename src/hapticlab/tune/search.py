"""The search: optuna's seeded TPE sampler over declared ranges, feasibility a hard constraint.

Each trial samples every :class:`~hapticlab.tunables.Tunable` in its declared range
(log-uniform for ``scale = "log"``); ``evaluate(values)`` returns
``(objective, feasible, record)``. An infeasible trial is reported to optuna with
the constraint value ``1`` (``Trial.set_constraint``; ``<= 0`` is feasible), so that TPE
models it apart (Watanabe et al., "c-TPE", 2023), and it never becomes the best.
"""

from __future__ import annotations

import math


def run_study(tunables, evaluate, budget: int, sense: str, seed: int = 0,
              evaluate_batch=None, batch_size: int = 1):
    """``budget`` trials; the list of records (``values``, ``objective``, ``feasible``,
    plus what ``evaluate`` adds) in trial order.

    With ``evaluate_batch`` (a list of values -> a list of ``evaluate``'s triples) and
    ``batch_size`` above 1, the trials are asked ``batch_size`` at a time with optuna's
    ask/tell (TPE then samples a batch from the trials told before it), measured
    together and told in order."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    records: list[dict] = []

    sampler = optuna.samplers.TPESampler(seed=seed,
                                         n_startup_trials=min(10, max(1, budget // 4)))
    study = optuna.create_study(direction="maximize" if sense == "max" else "minimize",
                                sampler=sampler)

    def objective(trial):
        values = {t.target: trial.suggest_float(t.target, t.lower, t.upper,
                                                log=t.scale == "log") for t in tunables}
        value, feasible, extra = evaluate(values)
        trial.set_constraint("stable", 0.0 if feasible else 1.0)
        records.append({"values": values, "objective": value, "feasible": feasible, **extra})
        if value is None or not math.isfinite(value):
            return -1e300 if sense == "max" else 1e300
        return value

    def told(value, sense_):
        if value is None or not math.isfinite(value):
            return -1e300 if sense_ == "max" else 1e300
        return value

    if evaluate_batch is None or batch_size <= 1:
        study.optimize(objective, n_trials=budget)
        return records
    while len(records) < budget:
        trials = [study.ask() for _ in range(min(batch_size, budget - len(records)))]
        values = [{t.target: trial.suggest_float(t.target, t.lower, t.upper,
                                                 log=t.scale == "log") for t in tunables}
                  for trial in trials]
        for trial, v, (value, feasible, extra) in zip(trials, values, evaluate_batch(values),
                                                      strict=True):
            trial.set_constraint("stable", 0.0 if feasible else 1.0)
            records.append({"values": v, "objective": value, "feasible": feasible, **extra})
            study.tell(trial, told(value, sense))
    return records


def best(records, sense: str):
    """The best feasible record, or None."""
    ok = [r for r in records if r["feasible"] and r["objective"] is not None]
    if not ok:
        return None
    return (max if sense == "max" else min)(ok, key=lambda r: r["objective"])


def pareto(records):
    """Feasible records not dominated in (rendered stiffness up, free-space force down)."""
    pts = [r for r in records if r["feasible"] and r.get("stiffness") is not None
           and r.get("free_space_force") is not None]
    front = [r for r in pts if not any(
        q["stiffness"] >= r["stiffness"] and q["free_space_force"] <= r["free_space_force"]
        and (q["stiffness"] > r["stiffness"] or q["free_space_force"] < r["free_space_force"])
        for q in pts)]
    return sorted(front, key=lambda r: r["stiffness"])
