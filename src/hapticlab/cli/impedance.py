"""``hapticlab impedance``: the rendered impedance as the formula, the sampled-loop model
and the identified figure, with the loop's poles and margins
(:func:`hapticlab.analysis.impedance.compare_impedance`)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from .. import progress
from ..errors import HapticlabError
from .common import (
    add_command,
    add_device,
    add_output,
    check_architectures,
    check_outputs,
    finite,
    flag_words,
    load_device,
    one_dof_scenario,
    print_json,
    print_warnings,
    refuse_unused,
)


def add_parser(sub) -> None:
    """Add ``impedance`` to the ``hapticlab`` sub-commands."""
    p = add_command(sub, "impedance", "rendered impedance: formula, sampled-loop model, "
                 "identified, and the loop's margins")
    p.add_argument("architecture", metavar="ARCH", nargs="?",
                   help="architecture name (hapticlab architectures); or --scenario")
    add_device(p)
    p.add_argument("--scenario", type=Path, metavar="FILE",
                   help="take the device, the architecture and its gains, the period, the "
                        "delay, the environment (free space or one wall) and the hand's "
                        "grasp from this scenario")
    p.add_argument("--wall-stiffness", type=finite, default=None, metavar="K",
                   help="measure in contact with a wall of this stiffness, N/m (default 0: "
                        "free space)")
    p.add_argument("--wall-damping", type=finite, default=None, metavar="B",
                   help="that wall's damping, N*s/m")
    p.add_argument("--band", type=_band, default=None, metavar="LOW:HIGH",
                   help="the multisine's band, Hz (default 0.5:10; HIGH below the Nyquist "
                        "frequency)")
    p.add_argument("--plot", type=Path, metavar="FILE",
                   help="write a Bode plot (.png, .pdf, .svg, ...)")
    add_output(p, "print one JSON object: frequencies, formula, model and identified "
                   "impedance, poles, margins")
    p.set_defaults(func=command)


def _impedance_setup(args: argparse.Namespace):
    """``(controller, hand_stiffness, hand_damping, where)`` from ARCH and the flags, or
    from ``--scenario`` (its device, gains, period, delay, one wall or free space, and
    its hand's grasp)."""
    from ..controllers import REGISTRY
    from ..environment import Environment, Wall
    from ..params import check_number

    if args.scenario is None:
        refuse_unused([(args.architecture is None, "impedance: give ARCH (hapticlab "
                         "architectures lists them) or --scenario FILE")])
        device = load_device(args.device)
        cls = REGISTRY[check_architectures("ARCH", [args.architecture], device)[0]]
        k = check_number("--wall-stiffness", args.wall_stiffness or 0.0,
                         {"ge": 0.0, "unit": "N/m"})
        b = check_number("--wall-damping", args.wall_damping or 0.0, {"unit": "N*s/m"})
        refuse_unused([(b != 0.0 and k == 0.0, "--wall-damping needs a wall: give "
                         "--wall-stiffness K > 0 too (without it the impedance is measured "
                         "in free space)")])
        env = Environment((Wall(0.0, 1.0, k, b),)) if k > 0 else Environment(())
        where = f"wall {k:g} N/m, {b:g} N*s/m" if k > 0 else "free space"
        return cls(cls.Params(), device, env, device.clock.sample_period), 0.0, 0.0, where
    refuse_unused([
        (args.architecture is not None, "give ARCH or --scenario, not both (the scenario "
         "names its architecture and gains)"),
        (args.device is not None, "give --device or --scenario, not both (the scenario "
         "names its device)"),
        (args.wall_stiffness is not None or args.wall_damping is not None,
         "--wall-stiffness and --wall-damping do not go with --scenario: the scenario's "
         "environment is the contact measured")])

    scenario = one_dof_scenario(args.scenario, "impedance")
    check_architectures("controller.architecture", [scenario.architecture.name], scenario.device)
    objects = scenario.environment.objects
    if len(objects) > 1 or len(scenario.environment.walls) != len(objects):
        kinds = ", ".join(f"{o.kind} at {o.position:g} m" if hasattr(o, "position") else
                          o.kind for o in objects)
        raise HapticlabError(
            f"--scenario = {str(args.scenario)!r} is not allowed here: its environment has "
            f"{kinds}; the impedance is measured in free space or pushed into one wall: keep "
            "one wall, or give objects = [] (a scenario without [environment] has the "
            "thesis's two walls)")
    ctrl = scenario.controller()
    op = scenario.operator
    w = scenario.environment.walls
    where = f"wall {w[0].stiffness:g} N/m, {w[0].damping:g} N*s/m at {w[0].position:g} m" \
        if w else "free space"
    if op.kind == "hand":
        where += (f", hand's grasp {op.stiffness:g} N/m, {op.damping:g} N*s/m (F is its "
                  "reference force; its motion is replaced by the multisine)")
    return ctrl, float(op.stiffness), float(op.damping), where


def _pole_lines(stability: dict, period: float) -> list[str]:
    """One line per pole (a conjugate pair once), the slowest first: ``z``, ``|z|``,
    its frequency and damping ratio from ``s = ln(z)/T``."""
    import cmath

    z = [complex(re, im) for re, im in stability["poles_z"]]
    if not z:
        return ["poles: none (no linear model of the loop)"]
    at_zero = sum(abs(p) < 1e-12 for p in z)
    z = sorted((p for p in z if abs(p) >= 1e-12 and p.imag >= -1e-15), key=lambda p: -abs(p))
    lines = [f"poles of the sampled loop (z; s = ln(z)/T), max |z| = "
             f"{stability['max_pole_magnitude']:.6f}:"]
    for p in z:
        s = cmath.log(p) / period
        if abs(p - 1.0) < 1e-6:
            what = "a free integrator" if abs(p - 1.0) < 1e-12 else f"s = {s.real:+.4g} /s"
        elif p.imag > 0:
            what = (f"{s.imag / (2 * math.pi):.4g} Hz, zeta {-s.real / abs(s):+.3g} (and its "
                    "conjugate)")
        else:
            what = f"real, s = {s.real:+.4g} /s"
        lines.append(f"  z = {p.real:+.6f}{p.imag:+.6f}j  |z| = {abs(p):.6f}  {what}")
    if at_zero:
        lines.append(f"  and {at_zero} at z = 0 (states a tick overwrites: held samples)")
    return lines


def _margin_lines(margins: dict | None) -> list[str]:
    if margins is None:
        return ["margins: none (no linear model of the loop)"]
    lines = ["margins of L(z), the controller's loop broken at the actuator (the duty):"]
    if margins["gain_margin"] is not None:
        db = margins["gain_margin_dB"]
        lines.append(f"  gain margin {margins['gain_margin']:.4g}"
                     + (f" ({db:+.3g} dB)" if db is not None else "")
                     + f" at the phase crossover, {margins['phase_crossover_Hz']:.4g} Hz")
    if margins["phase_margin_deg"] is not None:
        lines.append(f"  phase margin {margins['phase_margin_deg']:.3g} deg at the gain "
                     f"crossover, {margins['gain_crossover_Hz']:.4g} Hz")
    if margins["stability_margin"] is not None:
        lines.append(f"  stability margin min |1 + L| = {margins['stability_margin']:.3g}")
    lines += [f"  {n}" for n in margins["notes"]]
    return lines


def command(args: argparse.Namespace) -> int:
    from ..errors import ParameterError

    check_outputs({"--plot": (args.plot, "plot")})
    ctrl, hand_k, hand_b, where = _impedance_setup(args)
    from ..analysis.impedance import compare_impedance, plot_impedance  # after the check

    low, high = args.band if args.band is not None else (0.5, 10.0)
    # compare_impedance reports no progress inside: the bar counts it and the plot
    steps = 1 + bool(args.plot)
    try:
        with progress.Progress(steps, "impedance", unit="step") as bar:
            bar.label("identifying the impedance by simulation")
            out = compare_impedance(ctrl, low=low, high=high, hand_stiffness=hand_k,
                                    hand_damping=hand_b)
            if args.plot:
                from .common import staged

                bar.update("plotting")
                with staged(args.plot) as tmp:
                    plot_impedance(out, tmp)
    except ParameterError as err:
        raise ParameterError(flag_words(str(err), {"band": "--band"})) from None
    if args.plot:
        out["plot"] = str(args.plot)
    if args.scenario is not None:
        out["scenario"] = str(args.scenario)
    if args.json:
        print_json(out)
        return 0
    print(f"{out['architecture']} on {out['device']}, {where}: F/X (N/m) from {low:g} to "
          f"{high:g} Hz, period {out['period_s']:g} s, delay {out['delay_samples']} "
          "sample(s)")
    print(f"formula: {out['formula_label']}")
    columns = [("formula", out["formula_magnitude_N_per_m"])]
    if "thesis_formula_magnitude_N_per_m" in out:
        print(f"thesis formula: {out['thesis_formula_label']}")
        columns.append(("thesis formula", out["thesis_formula_magnitude_N_per_m"]))
    if out["model_magnitude_N_per_m"] is not None:
        print(f"model: {out['model_label']}")
        columns.append(("model", out["model_magnitude_N_per_m"]))
    if out["valid"]:
        ident = out
        columns += [("identified", out["identified_magnitude_N_per_m"])]
    elif out.get("unvalidated") is not None:
        ident = out["unvalidated"]
        print(f"identified: NOT A MEASUREMENT ({ident['note']})")
        columns += [("identified*", ident["identified_magnitude_N_per_m"])]
    else:
        ident = None
        print("identified: none (the loop is unstable: an identified impedance would not be "
              "a measurement)")
    if ident is not None:
        print("the identified figure against the formula: |Z| diff = (|Z_id| - |Z_f|)/|Z_f|, "
              "phase diff = arg(Z_id/Z_f), complex diff = |Z_id - Z_f|/|Z_f|")
    head = f"{'f (Hz)':>8} " + " ".join(f"{name:>14}" for name, _ in columns)
    if ident is not None:
        head += f" {'|Z| diff':>9} {'phase diff':>10} {'complex diff':>12}"
    print(head)
    for row, f in enumerate(out["frequency_Hz"]):
        line = f"{f:8.3g} " + " ".join(f"{values[row]:14.4g}" for _, values in columns)
        if ident is not None:
            line += (f" {ident['magnitude_relative_difference'][row]:9.1%}"
                     f" {ident['phase_difference_deg'][row]:10.1f}"
                     f" {ident['complex_relative_difference'][row]:12.1%}")
        print(line)
    print("\n".join(_pole_lines(out["stability"], out["period_s"])))
    print("\n".join(_margin_lines(out["margins"])))
    if args.plot:
        print(f"plot: {args.plot}")
    print_warnings(out["warnings"])
    return 0


def _band(text: str) -> tuple[float, float]:
    """``LOW:HIGH`` (Hz) of ``--band``: two finite numbers, ``0 < LOW < HIGH``."""
    parts = text.split(":")
    try:
        low, high = (float(p) for p in parts) if len(parts) == 2 else (None, None)
    except ValueError:
        low = high = None
    if low is None or not (math.isfinite(low) and math.isfinite(high) and 0 < low < high):
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: must be LOW:HIGH in Hz, "
                                         "two finite numbers with 0 < LOW < HIGH (e.g. "
                                         "0.5:200)")
    return low, high

