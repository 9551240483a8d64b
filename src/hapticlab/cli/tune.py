"""``hapticlab tune SCENARIO.toml --objective ... [--constraint ...] [--budget N] [--json]``.

Tunes the scenario's architecture's parameters that declare ``tune=`` ranges
(:mod:`hapticlab.tunables`), within those ranges, with optuna's seeded TPE
(:mod:`hapticlab.tune.search`); each trial is measured by
:func:`hapticlab.tune.objectives.measure` and is feasible only if stable on every
standard scenario of ``compare`` and within each ``--constraint``.

An n-joint scenario (``[device] preset`` an n-joint preset) is tuned for an n-DoF
``--objective`` over the fields named by ``--parameter PATH=LOW:HIGH[:log]``, or by a
bare ``--parameter PATH`` in the range its law declares; with no ``--parameter``, over
every field its law declares a range for, as the 1-DoF tune does
(:mod:`hapticlab.tune.ndof`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..errors import HapticlabError
from .common import check_outputs, staged

DEFAULT_BUDGET = 30


def add_parser(subparsers) -> None:
    """Add ``tune`` to the ``hapticlab`` sub-commands."""
    p = subparsers.add_parser(
        "tune", help="tune an architecture's declared gains, stability a hard constraint",
        description="Tune the scenario's architecture's tunable parameters within their "
                    "declared ranges with optuna (seeded TPE); a trial counts only if stable "
                    "on every standard scenario of compare.")
    p.add_argument("scenario", type=Path, help="scenario TOML (its device and architecture)")
    p.add_argument("--objective", required=True,
                   help="stiffness, free-space-force, zwidth-area, or e.g. "
                        "'stiffness=1,free-space-force=-0.5'")
    p.add_argument("--constraint", action="append", default=[],
                   help="METRIC<=VALUE or METRIC>=VALUE (free-space-force N, stiffness N/m, "
                        "max-penetration m, zwidth-area (N/m)*(N*s/m)); may be repeated")
    p.add_argument("--budget", type=int, default=DEFAULT_BUDGET,
                   help=f"trials (default {DEFAULT_BUDGET})")
    p.add_argument("--seed", type=int, default=0, help="the sampler's seed (default 0)")
    p.add_argument("--batch", type=int, default=None,
                   help="trials asked at once and measured together on the batch engine "
                        "(default 4; 1: one by one)")
    p.add_argument("--plot", type=Path, metavar="FILE",
                   help="draw the Pareto front of the stiffest stable wall against free-space "
                        "force (every feasible trial faint, the defaults and the tuned marked)")
    p.add_argument("--parameter", action="append", default=[], metavar="PATH[=LOW:HIGH[:log]]",
                   help="an n-joint scenario: a field to tune by its path, in [LOW, HIGH] "
                        "(e.g. environment.objects.0.stiffness=100:2000:log, "
                        "controller.viscous_compensation.1=0:0.002), or a bare PATH in the "
                        "range its law declares (controller.omega1); may be repeated; none: "
                        "every field the law declares a range for. Its objectives: "
                        "penetration-error, max-penetration, max-current, "
                        "settled-penetration=D, rendered-stiffness=K")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quiet", "-q", action="store_true",
                   help="no progress bars or notes on stderr (results, warnings and errors "
                        "still print)")
    p.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    """Run the tuning; print the report (or JSON); 0, or 2 on bad input (raised)."""
    from ..tune.objectives import parse_constraint, parse_objective

    check_outputs({"--plot": (args.plot, "plot")})  # before the trials
    if args.parameter or _names_articulated_preset(args.scenario):
        return _articulated(args)
    from ..tune.tuner import tune

    weights, sense = parse_objective(args.objective)
    constraints = [parse_constraint(c) for c in args.constraint]
    from ..tune.tuner import DEFAULT_BATCH

    batch = DEFAULT_BATCH if args.batch is None else args.batch
    if batch < 1:
        raise HapticlabError(f"--batch = {batch} is not allowed: must be a whole number of "
                             "trials, 1 or more")
    if args.budget < 1:
        raise HapticlabError(f"--budget = {args.budget} is not allowed: must be a whole number "
                             "of trials, 1 or more")
    from ..scenario import load_scenario
    scenario = load_scenario(args.scenario)
    if not hasattr(scenario, "architecture"):  # an n-joint scenario
        raise HapticlabError(f"{args.scenario}: an n-joint device's tune needs --parameter "
                             "PATH=LOW:HIGH[:log] (the fields to tune) and an n-DoF "
                             "--objective (penetration-error, max-penetration, max-current, "
                             "settled-penetration=D, rendered-stiffness=K)")
    from .. import progress

    # the trials, then the tuned and default parameters re-measured
    with progress.Progress(args.budget + 2, "tune", unit="trial") as bar:
        out = tune(scenario, weights, sense, args.objective, constraints, args.budget,
                   args.seed, batch, progress=bar.callback())
        if args.plot is not None:
            from ..plots.tune_plot import plot_tune

            bar.label("plotting")
            with staged(args.plot) as tmp:
                plot_tune(out, tmp)
            out["plot"] = str(args.plot)
    # tune measures the scenario's device and architecture on compare's scenarios: what is
    # wrong with the file's own scene and period is said, not fixed
    out["warnings"] = [f"the scenario {args.scenario}: {w}" for w in scenario.warnings] + \
        out["warnings"]
    if args.json:
        from ..analysis.estimate import jsonable

        # the same document form as every other command's --json (indented, no NaN)
        print(json.dumps(jsonable(out), indent=2, allow_nan=False))
    else:
        print("\n".join(report_lines(out)))
    return 0


def _names_articulated_preset(path: Path) -> bool:
    """Whether the scenario file's ``[device] preset`` is an n-joint preset (the scenario
    reader's own test); False for a file that cannot be read (the 1-DoF path says why)."""
    from ..device.presets import ARTICULATED_PRESETS
    from ..params import read_toml

    try:
        device = read_toml(path, "scenario").get("device", {})
    except HapticlabError:
        return False
    return isinstance(device, dict) and device.get("preset") in ARTICULATED_PRESETS


def _articulated(args: argparse.Namespace) -> int:
    """The n-joint tune (:mod:`hapticlab.tune.ndof`): its options checked, the trials, the
    report."""
    from ..tune.ndof import parse_objective, parse_parameter

    for flag, given in (("--constraint", args.constraint), ("--plot", args.plot)):
        if given:
            raise HapticlabError(f"{flag} is not allowed with --parameter: an n-joint tune "
                                 "has no constraints or Pareto plot yet")
    parse_objective(args.objective)
    parameters = [parse_parameter(p) for p in args.parameter]
    batch = 4 if args.batch is None else args.batch
    for flag, value in (("--batch", batch), ("--budget", args.budget)):
        if value < 1:
            raise HapticlabError(f"{flag} = {value} is not allowed: must be a whole number of "
                                 "trials, 1 or more")
    from .. import progress
    from ..params import read_toml
    from ..tune.ndof import tune_articulated

    data = read_toml(args.scenario, "scenario")
    with progress.Progress(args.budget + 2, "tune", unit="trial") as bar:
        out = tune_articulated(data, args.scenario.parent, args.objective, parameters,
                               args.budget, args.seed, batch, progress=bar.callback())
    if args.json:
        from ..analysis.estimate import jsonable

        print(json.dumps(jsonable(out), indent=2, allow_nan=False))
        return 0
    obj = out["objective"]
    lines = [f"tune {out['architecture']} on {out['device']} ({out['dof']} joints): "
             f"objective {obj['name']} (min, {obj['unit']}), {out['runs']} trials, "
             f"{out['feasible_trials']} feasible", "",
             f"{'parameter':<40} {'base':>12} {'tuned':>12}"]
    for path, value in out["parameters"].items():
        lines.append(f"{path:<40} {_g(out['defaults'][path]):>12} {_g(value):>12}")
    lines.append(f"{'objective':<40} {_g(obj['default']):>12} {_g(obj['tuned']):>12}")
    lines += [f"warning: {w}" for w in out["warnings"]]
    print("\n".join(lines))
    return 0


def _g(value) -> str:
    if hasattr(value, "text"):  # an Estimate: its relation shown with it (">= 1e9 N/m")
        return value.text().replace(f" {value.unit}", "")
    return "-" if value is None else (str(value) if isinstance(value, bool) else f"{value:.4g}")


def report_lines(out: dict) -> list[str]:
    """The text report: parameters, each metric tuned against default, the Pareto front."""
    obj = out["objective"]
    lines = [f"tune {out['architecture']} on {out['device']}: objective {obj['name']} "
             f"({obj['sense']}), {out['runs']} trials, {out['feasible_trials']} feasible",
             "", f"{'parameter':<28} {'default':>12} {'tuned':>12}"]
    for name, value in out["parameters"].items():
        lines.append(f"{name:<28} {_g(out['defaults'][name]):>12} {_g(value):>12}")
    lines += ["", f"{'metric':<34} {'default':>12} {'tuned':>12}",
              f"{'objective':<34} {_g(obj['default']):>12} {_g(obj['tuned']):>12}"]
    for key, label in (("stiffness", "stiffest stable wall (N/m)"),
                       ("free_space_force", "free-space force RMS (N)"),
                       ("max_penetration", "slow-push max penetration (m)"),
                       ("rendered_stiffness", "slow-push rendered stiffness (N/m)"),
                       ("zwidth_area_estimate", "Z-width area ((N/m)*(N*s/m))"),
                       ("stable", "stable on every standard scenario")):
        lines.append(f"{label:<34} {_g(out['metrics']['default'][key]):>12} "
                     f"{_g(out['metrics']['tuned'][key]):>12}")
    lines += ["", "Pareto front (feasible trials): stiffest stable wall against free-space force",
              f"{'stiffness (N/m)':>16} {'force RMS (N)':>14} {'rendered (N/m)':>15}  parameters"]
    for p in out["pareto"]:
        pars = ", ".join(f"{k}={v:.4g}" for k, v in p["parameters"].items())
        lines.append(f"{p['stiffness_N_per_m']:>16.4g} {p['free_space_force_rms_N']:>14.4g} "
                     f"{_g(p['rendered_stiffness_N_per_m']):>15}  {pars}")
    lines += [f"warning: {w}" for w in out["warnings"]]
    return lines
