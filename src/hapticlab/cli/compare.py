"""``hapticlab compare``: every architecture on the standard scenarios
(:func:`hapticlab.compare.compare`), the tables written by :mod:`hapticlab.compare_report`;
``--tuned`` tunes each first (:mod:`hapticlab.tune.compare_tuned`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from .. import progress
from ..errors import HapticlabError
from .common import (
    DeprecatedOption,
    add_architecture,
    add_command,
    add_device,
    add_output,
    architecture_names,
    check_architectures,
    check_outputs,
    finite,
    load_device,
    one_dof_scenario,
    plot_formats,
    print_json,
    whole,
)


def add_parser(sub) -> None:
    """Add ``compare`` to the ``hapticlab`` sub-commands."""
    p = add_command(sub, "compare", "every architecture on the standard scenarios")
    add_device(p)
    p.add_argument("--scenario", type=Path, metavar="FILE",
                   help="take the device, period and the gains of its architecture from this "
                        "scenario file, and run its environment and hand as one more scenario "
                        "(instead of --device)")
    add_architecture(p, "all that fit the device")
    p.add_argument("--architectures", dest="architecture", action=DeprecatedOption,
                   instead="--architecture", append=True)
    p.add_argument("--wall-stiffness", type=finite, default=2.0e4, metavar="K",
                   help="test wall stiffness, N/m (default 2e4)")
    p.add_argument("--report", type=Path, metavar="DIR",
                   help="write report.md and plots to this folder")
    p.add_argument("--low-inertia", default="phantom-premium", metavar="PRESET",
                   help="low-inertia preset for the impedance-against-admittance table "
                        "(default phantom-premium; '' to leave the table out)")
    p.add_argument("--tuned", action="store_true",
                   help="tune every architecture first (hapticlab tune) and compare them "
                        "at their tuned parameters; say which suits the device")
    p.add_argument("--objective", default=None,
                   help="with --tuned: the tune objective (default stiffness)")
    p.add_argument("--budget", type=whole, default=None,
                   help="with --tuned: trials per architecture (default 6)")
    p.add_argument("--seed", type=whole, default=None,
                   help="with --tuned: the sampler's seed (default 0)")
    add_output(p, "print one JSON object (rows, progression, table 1, design criteria; "
                   "with --tuned also tuning and choice) instead of the tables")
    p.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from ..errors import ParameterError
    from ..params import check_number

    check_outputs({"--report": (args.report, "dir")})
    user, given = None, None
    if args.scenario is not None:
        if args.device is not None:
            raise HapticlabError("give --scenario or --device, not both (a scenario names its "
                                 "device in [device] preset)")
        from ..compare import from_user_scenario

        device, given, user = from_user_scenario(one_dof_scenario(args.scenario, "compare"))
    else:
        device = load_device(args.device)
    # every name checked before the header prints and before compare's module loads
    names = None if args.architecture is None else check_architectures(
        "--architecture", architecture_names("--architecture", args.architecture), device)
    if given is not None and names is not None and not set(given) <= set(names):
        raise ParameterError(f"--architecture = {','.join(names)!r} leaves out the scenario's "
                             f"architecture {next(iter(given))!r}, whose gains --scenario "
                             "supplies: add it")
    stiffness = check_number("--wall-stiffness", args.wall_stiffness,
                             {"gt": 0.0, "unit": "N/m"})
    try:
        low = load_device(args.low_inertia) if args.low_inertia else None
    except ParameterError as err:
        raise ParameterError(str(err).replace("--device = ", "--low-inertia = ", 1)) from None
    tuned = _compare_tuning(args)
    from ..compare import compare, json_rows
    from ..compare_report import COLUMNS, table, table1_notes, write_report

    if not args.json:
        print(f"device {device.name}; metrics: {', '.join(label for _, label, _ in COLUMNS)}",
              flush=True)
    with progress.Progress(0, "compare") as bar:
        def show(scenario: str, rows: list[dict]) -> None:
            # each scenario's table as soon as its last run ends (the text, not --json)
            if not args.json:
                bar.write(f"\n{scenario}\n{table(rows, scenario)}")

        params = given
        if tuned is not None and given is not None:
            raise HapticlabError("give --scenario or --tuned, not both (the scenario supplies "
                                 "its architecture's gains; --tuned would replace them)")
        if tuned is not None:
            from ..compare import resolve_architectures
            from ..tune.compare_tuned import tune_all

            run, _ = resolve_architectures(device, names)
            bar.label("tuning")
            params, tuning = tune_all(device, run, *tuned,
                                      step=lambda name: bar.label(f"tuned {name}"))
        outcome = compare(device, names, stiffness, keep_results=args.report is not None,
                          low_inertia=low, criteria=True, progress=bar.callback(),
                          on_scenario=show, params=params,
                          extra=[user] if user is not None else None)
        if "table1" in outcome:  # table 1's claims said in words, beside its numbers
            outcome["table1_notes"] = table1_notes(
                outcome["table1"], {device.name: device, low.name: low})
        if tuned is not None:
            from ..tune.compare_tuned import choose

            for row in outcome["rows"]:
                row["tuned"] = row["architecture"] in params
            outcome["tuning"] = tuning
            outcome["choice"] = choose(outcome["rows"], tuning, tuned[0], tuned[1], tuned[2])
        if args.report is not None:
            from .common import staged_dir

            plot_formats()  # the command line picks the plotting backend
            bar.label("writing the report")
            with staged_dir(args.report) as folder:
                report = args.report / write_report(outcome, folder, device).name
    if args.json:
        data = json_rows(outcome)
        if tuned is not None:
            from ..analysis.estimate import jsonable

            data["tuning"] = jsonable(outcome["tuning"])
            data["choice"] = outcome["choice"]
        print_json(data)
        return 0
    if tuned is not None:
        print("\ntuned parameters (hapticlab tune, objective "
              f"{tuned[2]}, {tuned[3]} trials each)")
        for t in outcome["tuning"]:
            pars = ", ".join(f"{k}={v:.4g}" for k, v in t["parameters"].items())
            print(f"  {t['architecture']}: {pars if t['tuned'] else t['note']}")
        print(f"\n{outcome['choice']['line']}")
    for s in outcome["skipped"]:
        print(f"skipped {s['architecture']}: {s['reason']}")
    if "design_criteria" in outcome:
        from ..compare_report import criteria_markdown

        print("\ndesign criteria: stiffest stable wall against the thesis's 2000 N/m "
              "(20 N/cm)\n" + criteria_markdown(outcome["design_criteria"]))
        print(outcome["stiffer_wall"]["sentence"])
    if "table1" in outcome:
        from ..compare_report import table1_markdown

        print("\nthe thesis's table 1, measured\n" + table1_markdown(outcome["table1"]))
        for note in outcome.get("table1_notes", []):
            print(f"- {note}")
    if args.report is not None and not args.quiet:
        print(f"\nwrote {report}")
    return 0


def _compare_tuning(args: argparse.Namespace):
    """``(weights, sense, objective, budget, seed)`` for ``compare --tuned``, or None; the
    tuning flags without ``--tuned`` are refused (they would be ignored)."""
    given = [flag for flag, value in (("--objective", args.objective), ("--budget", args.budget),
                                      ("--seed", args.seed)) if value is not None]
    if not args.tuned:
        if given:
            raise HapticlabError(f"{given[0]} without --tuned: it would be ignored; add "
                                 "--tuned to tune every architecture first")
        return None
    from ..tune.compare_tuned import DEFAULT_BUDGET
    from ..tune.objectives import parse_objective

    objective = "stiffness" if args.objective is None else args.objective
    weights, sense = parse_objective(objective)
    budget = DEFAULT_BUDGET if args.budget is None else args.budget
    if budget < 1:
        raise HapticlabError(f"--budget = {budget} is not allowed: must be a whole number of "
                             "trials, 1 or more")
    return weights, sense, objective, budget, 0 if args.seed is None else args.seed

