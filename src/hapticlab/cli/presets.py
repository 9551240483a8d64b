"""``hapticlab presets [NAME]``: the device presets and their parameters.

Without a name: every 1-DoF preset (as before), then every n-joint preset, each with
its joint count, task axes and mechanism, the mechanism's parameters, each joint's
drive (one column per joint) and the figures at the mechanism's home posture. With a
name: that preset alone. ``--json``: ``{"presets": [1-DoF ...], "articulated_presets":
[n-joint ...]}`` (the 1-DoF list as before), or ``{"preset": ...}`` for one name.
"""

from __future__ import annotations

import argparse

from .common import (
    add_command,
    add_output,
    print_json,
)


def add_parser(sub) -> None:
    """Add ``presets`` to the ``hapticlab`` sub-commands."""
    p = add_command(sub, "presets", "list the device presets and their parameters")
    p.add_argument("name", nargs="?", default=None,
                   help="show this preset alone (a 1-DoF or an n-joint one)")
    add_output(p, "print one JSON object listing them")
    p.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from ..device.presets import ARTICULATED_PRESETS, PRESETS, get_preset

    if args.name is not None:
        described = get_preset(args.name).describe()  # an unknown name: one line, exit 2
        if args.json:
            print_json({"preset": described})
        elif args.name in PRESETS:
            _print_one_dof(described)
        else:
            _print_articulated(described)
        return 0
    one_dof = [get_preset(name).describe() for name in PRESETS]
    articulated = [get_preset(name).describe() for name in ARTICULATED_PRESETS]
    if args.json:
        print_json({"presets": one_dof, "articulated_presets": articulated})
        return 0
    for d in one_dof:
        _print_one_dof(d)
    for d in articulated:
        _print_articulated(d)
    return 0


def _print_one_dof(d: dict) -> None:
    print(f"{d['name']}: {d['description']}")
    for p in d["parameters"]:
        print(f"    {p['name']:>24} = {p['value']:<12.6g} {p['unit']:<10} {p['doc']}")
    for key, value in d["derived"].items():
        print(f"    {key:>24} = {value:.6g}")
    print()


def _number(value) -> str:
    """A parameter's value; an absent end stop (None: infinite, JSON has no infinity)."""
    return "none" if value is None else f"{value:.6g}"


def _numbers(values) -> str:
    return "none" if values is None else "[" + ", ".join(f"{v:.6g}" for v in values) + "]"


def _print_articulated(d: dict) -> None:
    width = 26  # the names' column: a link's dotted names are longer than the 1-DoF's
    print(f"{d['name']}: {d['description']}")
    print(f"    {d['dof']} joints, task axes {', '.join(d['task_axes'])}, mechanism "
          f"{d['mechanism']}, force sensor {'yes' if d['has_force_sensor'] else 'no'}")
    for p in d["mechanism_parameters"]:
        print(f"    {p['name']:>{width}} = {_number(p['value']):<12} {p['unit']:<10} {p['doc']}")
    # one column per joint: the joints' drives share their fields, in one order
    rows = [p["name"] for p in d["joints"][0]["parameters"]]
    table = {j["joint"]: {p["name"]: p for p in j["parameters"]} for j in d["joints"]}
    print((f"    {'joint':>{width}}   " + " ".join(f"{j:<12}" for j in table)).rstrip())
    for name in rows:
        first = table[0][name]
        values = " ".join(f"{_number(table[j][name]['value']):<12}" for j in table)
        print(f"    {name:>{width}} = {values} {first['unit']:<10} {first['doc']}")
    units = sorted(set(d["joint_units"]))
    print(f"    {'home_q':>{width}} = {_numbers(d['home_q'])} {'/'.join(units)}")
    for key, value in d["derived_at_home"].items():
        print(f"    {key:>{width}} = {_numbers(value)}")
    for warning in d["warnings"]:
        print(f"    warning: {warning}")
    print()
