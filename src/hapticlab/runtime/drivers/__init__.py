"""Drivers by URL: ``sim``, ``udp://HOST:PORT``, ``serial:PATH`` (docs/drivers.md).

:data:`DRIVERS` maps a URL scheme to how its driver is made; a new driver
is one class (:class:`hapticlab.runtime.driver.Driver`) and one entry here.
A driver that lives outside hapticlab needs no entry: ``python:MODULE:CLASS``
imports ``MODULE`` in the loop's process and makes ``CLASS(url, scenario,
period)``, ``url`` the :class:`DeviceURL` (its ``path`` holds ``MODULE:CLASS``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass

from ...errors import HapticlabError
from ..driver import Driver

ALLOWED = "sim, udp://HOST:PORT, serial:PATH or python:MODULE:CLASS"


@dataclass(frozen=True)
class DeviceURL:
    """A parsed ``--device``: its scheme and what follows it."""

    text: str
    scheme: str
    host: str = ""
    port: int = 0
    path: str = ""


def _bad(text: str, why: str) -> HapticlabError:
    return HapticlabError(f"--device {text!r} is not allowed: {why}; use {ALLOWED}")


def parse_device_url(text: str) -> DeviceURL:
    """Check a device URL's form (not whether the device answers)."""
    if text == "sim":
        return DeviceURL(text, "sim")
    if text.startswith("udp://"):
        host, sep, port = text[len("udp://"):].rpartition(":")
        if not sep or not host:
            raise _bad(text, "a UDP device needs a host and a port")
        try:
            number = int(port)
        except ValueError:
            raise _bad(text, f"port {port!r} is not a number") from None
        if not 1 <= number <= 65535:
            raise _bad(text, f"port {number} is outside 1-65535")
        return DeviceURL(text, "udp", host=host, port=number)
    if text.startswith("serial:"):
        path = text[len("serial:"):]
        if not path:
            raise _bad(text, "a serial device needs a path")
        return DeviceURL(text, "serial", path=path)
    if text.startswith("python:"):
        module, sep, name = text[len("python:"):].rpartition(":")
        if not sep or not module or not name.isidentifier():
            raise _bad(text, "a python driver is named python:MODULE:CLASS")
        return DeviceURL(text, "python", path=f"{module}:{name}")
    scheme = text.split(":", 1)[0] if ":" in text else text
    raise _bad(text, f"unknown device scheme {scheme!r}")


def check_reachable(url: DeviceURL) -> None:
    """Refuse at once what can be told without opening the device: a missing serial path."""
    if url.scheme == "serial" and not os.path.exists(url.path):
        raise HapticlabError(
            f"serial:{url.path}: no such device (is the board plugged in? on Linux it is "
            "usually /dev/ttyACM0 or /dev/ttyUSB0)")


def _sim(url: DeviceURL, scenario, period: float) -> Driver:
    from ..sim_device import SimDevice
    from .sim import SimDriver

    sim = scenario.simulation
    device = SimDevice(scenario.device, scenario.operator, period, sim.substeps, sim.seed,
                       sim.initial_position)
    return SimDriver(device, 0 if sim.delay is None else sim.delay)


def _udp(url: DeviceURL, scenario, period: float) -> Driver:
    from .udp import UdpDriver

    return UdpDriver(url.host, url.port, period)


def _serial(url: DeviceURL, scenario, period: float) -> Driver:
    from .serial import SerialDriver

    return SerialDriver(url.path, scenario.device, period)


def _python(url: DeviceURL, scenario, period: float) -> Driver:
    import importlib

    module, name = url.path.rsplit(":", 1)
    try:
        cls = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as err:
        raise HapticlabError(f"--device {url.text!r}: cannot load the driver class "
                             f"({type(err).__name__}: {err})") from None
    return cls(url, scenario, period)


#: scheme -> ``make(url, scenario, period) -> Driver`` (not yet opened)
DRIVERS: dict[str, Callable[[DeviceURL, object, float], Driver]] = {
    "sim": _sim, "udp": _udp, "serial": _serial, "python": _python,
}


def make_driver(url: DeviceURL, scenario, period: float, **driver_kwargs) -> Driver:
    return DRIVERS[url.scheme](url, scenario, period, **driver_kwargs)


def orphan_guard(url: DeviceURL, scenario, period: float):
    """Contract C2 of issue 18 (H-proto's to implement): what lets the main process zero
    the device when the loop's process dies; None where there is none (sim: the device
    dies with the loop). Placeholder until H-proto's branch is merged."""
    return None
