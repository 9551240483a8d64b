"""Tuning an n-joint scenario: fields by path, an n-DoF objective, optuna's seeded TPE.

The 1-DoF tuner (:mod:`.tuner`) tunes an architecture's declared gains on compare's
standard scenarios. An n-joint scenario has no standard scenarios yet, and its laws
may declare no gain (the task-space open-loop impedance has two switches), so here the
user names what to tune: ``--parameter PATH=LOW:HIGH[:log]``, a field path of the
scenario as a sweep's axis names it (:mod:`hapticlab.sweep.spec`: a joint's
``device.joints.1.motor.resistance``, ``environment.objects.0.stiffness``,
``operator.force.1``, ``controller.viscous_compensation.1`` even where the file leaves
that list to the law's default), searched in ``[LOW, HIGH]`` (log-uniform with
``:log``) by the search of :mod:`.search`. A bare ``--parameter PATH`` takes the range
the law declares for that field, or for that joint's entry of a per-joint field
(:func:`hapticlab.controllers.task_law.task_tunables`, as the 1-DoF tuner takes
:func:`hapticlab.tunables.scene_tunables`': the declared range widened to take in the
scenario's own value); a path with no declared range is
refused in one line that lists the declared ones. Each trial is the scenario with the
trial's values, run through the n-joint batch
(:mod:`hapticlab.engine.articulated_batch`, ``batch`` trials at a time) and measured by
:mod:`hapticlab.sweep.ndof_metrics`.

Objectives (``--objective``), all minimised; ``J`` of one run:

* ``penetration-error``: ``|d_s - F/k|``, the settled penetration against the ideal
  spring's (m);
* ``settled-penetration=D``: ``|d_s - D|`` (m), a target depth;
* ``rendered-stiffness=K``: ``|F/d_s - K| / K`` (1), a target stiffness felt;
* ``max-penetration``: ``max_k d`` (m);
* ``max-current``: ``max_j max_k |i_j|`` (A), the largest joint current.

A trial is feasible when its objective is a valid measurement (not NaN:
:mod:`hapticlab.sweep.ndof_metrics` says when it is not, and the trial keeps why);
the best feasible trial is re-run and reported beside the base scenario's own values.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

from ..errors import HapticlabError, ParameterError
from . import search

#: objective -> (the metric columns it reads, whether it takes a target)
OBJECTIVES = {"penetration-error": ("penetration_error_m", False),
              "settled-penetration": ("settled_penetration_m", True),
              "rendered-stiffness": ("rendered_stiffness_N_per_m", True),
              "max-penetration": ("max_penetration_m", False),
              "max-current": ("max_current_A", False)}
UNITS = {"penetration-error": "m", "settled-penetration": "m", "rendered-stiffness": "1",
         "max-penetration": "m", "max-current": "A"}


@dataclass(frozen=True)
class Parameter:
    """One tuned field: its path (``target``), range and scale (what :func:`search.run_study`
    samples). ``lower``, ``upper`` and ``scale`` are None for a bare path until
    :func:`declared_parameters` gives them the law's declared range; ``declared`` says
    where the range came from."""

    target: str
    lower: float | None
    upper: float | None
    scale: str | None = "linear"
    declared: bool = False


def _allowed() -> str:
    return ("penetration-error, max-penetration, max-current, settled-penetration=D (m) or "
            "rendered-stiffness=K (N/m)")


def parse_objective(text: str) -> tuple[str, float | None]:
    """``(name, target)``; one line naming what is allowed."""
    name, eq, value = (text or "").partition("=")
    name = name.strip()
    if name not in OBJECTIVES:
        raise HapticlabError(f"--objective = {text!r} is not allowed for an n-joint scenario: "
                             f"must be {_allowed()}")
    wants = OBJECTIVES[name][1]
    if not wants:
        if eq:
            raise HapticlabError(f"--objective = {text!r} is not allowed: {name} takes no "
                                 "target (minimised)")
        return name, None
    try:
        target = float(value)
    except ValueError:
        target = math.nan
    if not eq or not math.isfinite(target) or not target > 0.0:
        raise HapticlabError(f"--objective = {text!r} is not allowed: {name} needs a target "
                             f"> 0, e.g. {name}={'0.002' if UNITS[name] == 'm' else '500'}")
    return name, target


def parse_parameter(text: str) -> Parameter:
    """``PATH`` (the law's declared range, :func:`declared_parameters`), ``PATH=LOW:HIGH``
    or ``PATH=LOW:HIGH:log``; one line otherwise (the path itself is checked against the
    scenario by :func:`check_parameters`)."""
    path, eq, rng = (text or "").partition("=")
    parts = rng.split(":")
    bad = (f"--parameter = {text!r} is not allowed: must be PATH (the law's declared "
           "range), PATH=LOW:HIGH or PATH=LOW:HIGH:log, e.g. controller.omega1 or "
           "environment.objects.0.stiffness=100:2000:log")
    if not eq and path.strip() and " " not in path.strip():
        return Parameter(path.strip(), None, None, None)
    if not eq or not path.strip() or len(parts) not in (2, 3):
        raise HapticlabError(bad)
    try:
        lower, upper = float(parts[0]), float(parts[1])
    except ValueError:
        raise HapticlabError(bad) from None
    scale = parts[2] if len(parts) == 3 else "linear"
    if scale not in ("linear", "log"):
        raise HapticlabError(f"--parameter = {text!r}: the scale {scale!r} is not allowed: "
                             "must be linear or log")
    if not (math.isfinite(lower) and math.isfinite(upper) and lower < upper):
        raise HapticlabError(f"--parameter = {text!r}: LOW and HIGH must be finite with "
                             "LOW < HIGH")
    if scale == "log" and not lower > 0.0:
        raise HapticlabError(f"--parameter = {text!r}: a log range needs LOW > 0")
    return Parameter(path.strip(), lower, upper, scale)


def law_ranges(law) -> dict:
    """``{target: (lower, upper, scale)}``: every field of ``law`` that declares a ``tune=``
    range, evaluated for its device: :func:`hapticlab.controllers.task_law.task_tunables`'s
    range (widened to take in the value in use, as the 1-DoF
    :func:`hapticlab.tunables.scene_tunables`), and for a field whose value in use is
    derived per task axis (no one number, so ``task_tunables`` leaves it out: the
    motion-feedback mass) the declared range itself; a per-joint field with a declared
    range gives each joint's, ``controller.FIELD.J``."""
    from ..controllers.task_law import task_tunables
    from ..params import declared_fields
    from ..tunables import declared_range

    widened = {t.target: (t.lower, t.upper, t.scale) for t in task_tunables(law)}
    out = {}
    for f in declared_fields(law.params):
        target = f"controller.{f.name}"
        rng = widened.get(target) or declared_range(f.metadata, law.device)
        if rng is not None:
            out[target] = rng
        # a per-joint field's joints, controller.FIELD.J (task_tunables)
        out.update((t, r) for t, r in widened.items() if t.startswith(target + "."))
    return out


def declared_parameters(law, parameters) -> list[Parameter]:
    """``parameters`` with each bare path given the range ``law`` declares for it
    (:func:`law_ranges`); a range given on the command line is kept. A bare path the law
    declares no range for is refused in one line that names the path and lists the
    declared ones with their ranges."""
    from ..params import declared_fields

    ranges = law_ranges(law)
    units = {f"controller.{f.name}": f.metadata.get("unit", "")
             for f in declared_fields(law.params)}
    units.update((t, units[t.rsplit(".", 1)[0]]) for t in ranges if t not in units)
    out = []
    for p in parameters:
        if p.lower is not None:
            out.append(p)
            continue
        head, _, index = p.target.rpartition(".")
        joints = [t for t in ranges if t.rpartition(".")[0] == head] if head else []
        if p.target not in ranges and joints and f"{head}.0" in joints:
            # a per-joint field's entry past its joints (task_tunables names them 0..n-1)
            raise HapticlabError(
                f"--parameter = {p.target!r}: index {index} is not allowed: {head} has one "
                f"entry per joint, indices 0..{len(joints) - 1}")
        if p.target not in ranges:
            listed = ", ".join(
                f"{target} ({lo:.6g} to {hi:.6g}"
                + (f" {units[target]}" if units[target] not in ("", "1") else "")
                + f", {scale})" for target, (lo, hi, scale) in ranges.items()) or "none"
            raise HapticlabError(
                f"--parameter = {p.target!r} is not allowed without a range: architecture "
                f"{law.name!r} declares none for it; give {p.target}=LOW:HIGH[:log], or a "
                f"path with a declared range: {listed}")
        lower, upper, scale = ranges[p.target]
        out.append(Parameter(p.target, lower, upper, scale, declared=True))
    return out


def check_parameters(data: dict, base_dir, parameters, metric: str):
    """The sweep spec whose axes are the parameters' ends (so that each path and both ends
    are checked on the scenario as a sweep's axes are, with the field named), measuring
    ``metric``."""
    from ..sweep.spec import SECTIONS, sweep_from_dict

    if not parameters:
        raise HapticlabError("an n-joint scenario's tune needs --parameter PATH=LOW:HIGH[:log] "
                             "(the fields to tune, e.g. environment.objects.0.stiffness): its "
                             "architecture declares no tune= range")
    paths = [p.target for p in parameters]
    if len(set(paths)) != len(paths):
        raise HapticlabError(f"--parameter names a field twice: {', '.join(paths)}")
    sweep = {k: copy.deepcopy(v) for k, v in data.items() if k in SECTIONS}
    sweep["metrics"] = [metric]
    sweep["axes"] = {p.target: [p.lower, p.upper] for p in parameters}
    try:
        return sweep_from_dict(sweep, base_dir)
    except ParameterError as err:
        text = str(err).replace("axes.", "--parameter ", 1)
        raise HapticlabError(text) from None


def objective_of(name: str, target: float | None, values: dict) -> float:
    """``J`` of one run's metric columns (NaN where the figure is not measured)."""
    if name == "max-current":
        return max(v for k, v in values.items() if k.endswith(".max_current_A"))
    value = values[OBJECTIVES[name][0]]
    if name == "penetration-error":
        return abs(value)
    if name == "settled-penetration":
        return abs(value - target)
    if name == "rendered-stiffness":
        return abs(value - target) / target
    return value


def tune_articulated(data: dict, base_dir, objective: str, parameters, budget: int,
                     seed: int = 0, batch: int = 4, progress=None) -> dict:
    """Tune an n-joint scenario (``data``: the parsed file) over ``parameters``
    (:class:`Parameter` s) for ``objective`` (:func:`parse_objective`'s text); the JSON
    object of ``hapticlab tune --json``. ``progress(done, total, label)``: after each
    batch of trials and each of the two closing runs, of ``budget + 2``."""
    from ..device.presets import ARTICULATED_PRESETS
    from ..scenario import scenario_from_dict
    from ..sweep.ndof_points import run_scenarios

    name, target = parse_objective(objective)
    metric = OBJECTIVES[name][0]
    device = data.get("device", {})
    # the scenario reader's own test (scenario._articulated), before a 1-DoF scenario's
    # controller is built only to be refused
    if not isinstance(device, dict) or device.get("preset") not in ARTICULATED_PRESETS:
        raise HapticlabError("--parameter tunes the fields of an n-joint scenario; this "
                             "scenario's device has one joint: tune its architecture's gains "
                             "without --parameter")
    base = scenario_from_dict(copy.deepcopy(data), base_dir)
    if not parameters:  # as the 1-DoF tune: every field the law declares a range for
        parameters = [Parameter(target, None, None, None) for target in law_ranges(base.law)]
    parameters = declared_parameters(base.law, parameters)
    spec = check_parameters(data, base_dir, parameters, metric)
    total, done = budget + 2, [0]

    def step(label: str, n: int = 1) -> None:
        done[0] += n
        if progress is not None:
            progress(done[0], total, label)

    def measure(values_list):
        scenarios = [scenario_from_dict(spec.scenario_dict(tuple(v[p.target]
                                                                 for p in parameters)),
                                        base_dir) for v in values_list]
        out = []
        for group in _groups(scenarios):
            rows, notes = run_scenarios(spec.metrics, [scenarios[i] for i in group])
            out += [(i, r, w) for i, r, w in zip(group, rows, notes, strict=True)]
        return [(r, w) for _, r, w in sorted(out, key=lambda t: t[0])]

    def judged(row, note):
        value = objective_of(name, target, row)
        feasible = math.isfinite(value)
        return (value if feasible else None), feasible, {"row": row, "warnings": note}

    def evaluate_batch(values_list):
        out = [judged(r, w) for r, w in measure(values_list)]
        step(f"trial {done[0] + len(values_list)}", len(values_list))
        return out

    def evaluate_one(values):
        return evaluate_batch([values])[0]

    records = search.run_study(parameters, evaluate_one, budget, "min", seed, evaluate_batch,
                               batch)
    top = search.best(records, "min")
    defaults = {p.target: _base_value(spec, base, p.target) for p in parameters}
    warnings = []
    infeasible = [r for r in records if not r["feasible"]]
    if infeasible:
        warnings.append(f"{len(infeasible)} of the {budget} trials could not measure the "
                        f"objective (first: {infeasible[0]['warnings'] or 'NaN'}): counted "
                        "infeasible")
    if top is None:
        warnings.append(f"none of the {budget} trials measured the objective: the base "
                        "scenario's values are reported")
        tuned_values = None
    else:
        tuned_values = dict(top["values"])
    tuned_row, tuned_note = (measure([tuned_values])[0] if tuned_values is not None
                             else (None, ""))
    step("the tuned parameters re-run")
    default_rows, default_notes = run_scenarios(spec.metrics, [base])
    step("the base scenario run")
    default_obj = objective_of(name, target, default_rows[0])
    tuned_obj = None if tuned_row is None else objective_of(name, target, tuned_row)
    for which, note in (("tuned", tuned_note), ("base", default_notes[0])):
        if note:
            warnings.append(f"the {which} run: {note}")
    return {
        "device": base.device.name, "architecture": base.law.name, "dof": base.device.dof,
        "parameters": tuned_values if tuned_values is not None else defaults,
        "defaults": defaults,
        "ranges": {p.target: {"lower": p.lower, "upper": p.upper, "scale": p.scale,
                              "declared": p.declared} for p in parameters},
        "objective": {"name": objective, "sense": "min", "unit": UNITS[name],
                      "tuned": _finite(tuned_obj), "default": _finite(default_obj)},
        "runs": len(records), "feasible_trials": sum(r["feasible"] for r in records),
        "metrics": {"tuned": None if tuned_row is None else _jsonable_row(tuned_row),
                    "default": _jsonable_row(default_rows[0])},
        "trials": [{"parameters": r["values"], "feasible": bool(r["feasible"]),
                    "objective": r["objective"]} for r in records],
        "warnings": warnings,
    }


def _groups(scenarios) -> list[list[int]]:
    """Indices of ``scenarios`` by batch group (a duration or a device kind may differ)."""
    from ..sweep.ndof_points import group_key

    groups: dict[tuple, list[int]] = {}
    for i, s in enumerate(scenarios):
        groups.setdefault(group_key(s), []).append(i)
    return list(groups.values())


def _base_value(spec, base, path: str):
    """The value the base scenario (``base``, built) uses at ``path``: the file's; where
    the file leaves a list to its default, the entry of the list in use (the law's
    derived value, :mod:`hapticlab.sweep.joint_fields`); where it leaves a controller's
    field out, the law's value in use (:meth:`TaskLaw.resolved`); a device's field, the
    preset's. None where no one number is in use there."""
    from ..sweep.joint_fields import list_in_use
    from ..sweep.spec import table_value

    axis = next(a for a in spec.axes if a.path == path)
    tokens = axis.tokens
    if axis.fill is not None and not isinstance(table_value(spec.base, axis.fill), list):
        return list_in_use(base, axis.fill)[0][tokens[-1]]
    node = spec.base
    for token in tokens:
        if isinstance(node, list) and isinstance(token, int) and token < len(node):
            node = node[token]
        elif isinstance(node, dict) and token in node:
            node = node[token]
        else:
            node = _in_use(base, tokens)
            break
    return node if isinstance(node, int | float) and not isinstance(node, bool) else None


def _in_use(base, tokens: tuple):
    """The value of the built ``base`` at a path its file does not write (the module's
    sections: a controller's field, a joint's component field, a mechanism's field)."""
    if len(tokens) == 2 and tokens[0] == "controller":
        return base.law.resolved(tokens[1])
    if tokens[0] == "device":
        device = base.device
        if len(tokens) == 5 and tokens[1] == "joints" and str(tokens[2]).isdigit() \
                and int(tokens[2]) < device.dof:
            component = device.joints[int(tokens[2])].components().get(tokens[3])
            return getattr(component, tokens[4], None)
        if len(tokens) == 2:
            return getattr(device.mechanism, tokens[1], None)
    return None


def _finite(value):
    return None if value is None or not math.isfinite(value) else float(value)


def _jsonable_row(row: dict) -> dict:
    return {k: _finite(v) for k, v in row.items()}
