"""``hapticlab stability``: how stiff a sampled virtual wall can be
(:func:`hapticlab.analysis.stability.wall_bounds`), from flags, a device preset or a
scenario (its loop's damping term by term, and each environment object's passivity)."""

from __future__ import annotations

import argparse
from pathlib import Path

from .. import progress
from ..errors import HapticlabError
from .common import (
    add_command,
    add_device,
    add_output,
    finite,
    flag_words,
    load_device,
    one_dof_scenario,
    print_json,
    print_warnings,
    whole,
)


def add_parser(sub) -> None:
    """Add ``stability`` to the ``hapticlab`` sub-commands."""
    p = add_command(sub, "stability", "how stiff a sampled virtual wall can be")
    p.add_argument("--mass", type=finite, help="device mass m, kg")
    p.add_argument("--damping", type=finite, help="device damping b, N*s/m")
    p.add_argument("--period", type=finite, help="sample period T, s")
    p.add_argument("--virtual-damping", type=finite, default=0.0,
                   help="wall damping B, N*s/m (either sign: negative cancels device damping)")
    p.add_argument("--delay", type=whole, default=None,
                   help="computation delay, samples (default 0, or the scenario's)")
    p.add_argument("--coulomb", type=finite, help="Coulomb friction F_c, N")
    p.add_argument("--resolution", type=finite, help="encoder resolution dx, m")
    add_device(p, "take m, b, F_c, dx and T from this device preset (flags given override "
                   "them; b is the mechanism's plus the drive's back-EMF damping)")
    p.add_argument("--drive", choices=("voltage", "current"), default=None,
                   help="with --device: the drive assumed (voltage: back-EMF adds "
                        "k_t k_e / (P^2 R) of damping, the default; current: a current loop "
                        "compensates it)")
    p.add_argument("--scenario", type=Path, metavar="FILE",
                   help="take m, b, F_c, dx, T and the delay from this scenario (b: the "
                        "mechanism's, its architecture's drive's, its law's and its hand's "
                        "damping, term by term), and add the passivity condition of each of "
                        "its environment objects")
    add_output(p, "print one JSON object of the bounds and their warnings")
    p.set_defaults(func=command)


_STABILITY_FLAGS = {"mass": "--mass", "damping": "--damping", "period": "--period",
                    "virtual_damping": "--virtual-damping", "delay": "--delay",
                    "coulomb": "--coulomb", "resolution": "--resolution"}


def command(args: argparse.Namespace) -> int:
    from ..errors import ParameterError

    mass, damping, coulomb, resolution = args.mass, args.damping, args.coulomb, args.resolution
    delay, scenario = args.delay, None
    if args.scenario is not None:
        if args.device:
            raise HapticlabError("give --scenario or --device, not both (a scenario names its "
                                 "device in [device] preset)")

        scenario = one_dof_scenario(args.scenario, "stability")
    loop = None
    if args.drive is not None and not args.device:
        raise HapticlabError(f"--drive = {args.drive!r} is not allowed here: give it with "
                             "--device only (a scenario's architecture decides its drive; "
                             "--damping alone is the whole damping)")
    if args.device or scenario is not None:
        from ..analysis.loop_damping import loop_damping

        d = scenario.device if scenario is not None else load_device(args.device)
        mass = d.mass if mass is None else mass
        # the damping the loop has, term by term: the mechanism's, the back-EMF's under the
        # drive the architecture uses, the law's own terms and the hand's
        if scenario is not None:
            loop = loop_damping(d, scenario.controller(), scenario.operator,
                                period=scenario.period)
        else:
            loop = loop_damping(d, drive=args.drive, period=d.clock.sample_period)
        if damping is None:
            damping = loop["total_Ns_per_m"]
            if damping < 0.0:
                raise HapticlabError(
                    f"the loop's damping is {damping:.4g} N*s/m, below zero ("
                    + ", ".join(f"{k} {v:.4g}" for k, v in loop["terms"].items())
                    + "): no wall is stable on it")
        else:
            loop = {**loop, "warnings": [*loop["warnings"], f"--damping {damping:g} given: "
                    "it replaces the total of the terms"]}
        coulomb = d.friction.coulomb_friction if coulomb is None else coulomb
        resolution = d.position_quantum if resolution is None else resolution
        own_period = scenario.period if scenario is not None else d.clock.sample_period
        period = own_period if args.period is None else args.period
        if scenario is not None and delay is None:
            delay = scenario.simulation.delay or 0
    else:
        period = args.period
    delay = 0 if delay is None else delay
    for name, value in (("--mass", mass), ("--damping", damping), ("--period", period)):
        if value is None:
            raise HapticlabError(f"{name} is missing (or give --device PRESET)")
    if (coulomb is None) != (resolution is None):
        raise HapticlabError("give --coulomb and --resolution together")
    if resolution == 0.0:  # a preset with an ideal encoder: no quantization bound
        coulomb = resolution = None
    # the bisection on K (analysis/stability.py) reports no progress: the bar counts the
    # command's own steps, loading python-control and scipy (about 1 s), the closed-form
    # bounds, and the simulated bound (which loads the engine); the last call recomputes
    # the closed forms (tens of ms) so that its document is wall_bounds' own
    with progress.Progress(3, "stability", unit="step") as bar:
        bar.set(0, 3, "loading the analysis")
        from ..analysis import stability as st

        bound_args = (mass, damping, period, args.virtual_damping, delay, coulomb,
                      resolution)
        bar.update("closed-form bounds")
        try:
            st.wall_bounds(*bound_args, simulated=False)
            bar.update("simulated bound: bisection on K with the engine")
            out = st.wall_bounds(*bound_args)
        except ParameterError as err:
            raise ParameterError(flag_words(str(err), _STABILITY_FLAGS)) from None
        bar.update("")
    if loop is not None:
        out["damping_terms"] = loop["terms"]
        out["drive"] = loop["drive"]
        out["warnings"] = [*loop["warnings"], *out["warnings"]]
        hand = loop["terms"].get("hand", 0.0)
        if hand > 0.0 and args.damping is None:
            alone = damping - hand
            out["without_hand"] = {
                "damping_Ns_per_m": alone,
                "passive_max_stiffness": st.passive_max_stiffness(
                    mass, alone, period, args.virtual_damping, delay),
                "stable_max_stiffness": st.stable_max_stiffness(
                    mass, alone, period, args.virtual_damping, delay)}
    passivity = None
    if scenario is not None:
        # the scenario's own objects: Colgate and Schenkel's condition on each object's own
        # H(z) (exact for linear objects and the virtual mass, slope-bounded for detents,
        # texture and buttons: analysis/environment_passivity.py), on the loop's total damping
        passivity = st.environment_passivity(scenario.environment, damping, period, delay)
        out["environment_passivity"] = passivity
        out["warnings"] = [*out["warnings"], *passivity["warnings"], *scenario.warnings]
    if args.json:
        print_json(out)
        return 0
    for key, value in out.items():
        if key in ("warnings", "environment_passivity"):
            continue
        if hasattr(value, "text"):
            text = value.text(".6g") + (f"  ({value.note})" if value.note else "")
        elif key == "passive_max_stiffness_linear_form":
            text = (f"{value['value']:.6g} {value['unit']}  (literature extra: "
                    f"{value['rule']}, {value['source']}; not a bound)")
        elif key == "damping_terms":
            text = ", ".join(f"{k} {v:.4g}" for k, v in value.items()) + " N*s/m"
        elif key == "without_hand":
            text = (f"b = {value['damping_Ns_per_m']:.4g} N*s/m: passive "
                    f"{value['passive_max_stiffness'].text('.6g')}, stable "
                    f"{value['stable_max_stiffness'].text('.6g')}")
        else:
            text = f"{value:.6g}" if isinstance(value, float) else str(value)
        print(f"{key:>32}: {text}")
    if passivity is not None:
        print("\n".join(st.environment_passivity_lines(passivity)))
    print_warnings(out["warnings"])
    return 0

