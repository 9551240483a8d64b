"""Shared helpers for the tests."""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from hapticlab.device import get_preset


def frictionless(device, **overrides):
    """The device with dry friction and gravity off (plus any overrides)."""
    values = {"coulomb_friction": 0.0, "static_friction": 0.0, "inclination": 0.0, **overrides}
    return device.with_overrides(values)


def ideal_sensors(device):
    """The device with an ideal encoder and unfiltered, noise-free sensors."""
    d = device.with_overrides({"counts_per_rev": 0, "current_filter_cutoff": 0.0})
    if d.force_sensor is not None:
        d = dataclasses.replace(d, force_sensor=dataclasses.replace(
            d.force_sensor, force_filter_cutoff=0.0, force_noise=0.0, force_offset=0.0))
    return d


@pytest.fixture
def kth():
    return get_preset("kth-ballscrew")


def run_tune(argv, capsys):
    """``hapticlab tune ARGV`` through its own parser: (exit status, stdout)."""
    from hapticlab.tune import cli

    parser = argparse.ArgumentParser()
    cli.add_parser(parser.add_subparsers())
    args = parser.parse_args(["tune", *argv])
    code = args.func(args)
    return code, capsys.readouterr().out
