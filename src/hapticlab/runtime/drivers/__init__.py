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
from typing import Protocol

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
    #: udp: the server's key file ("" for the default path, udp_protocol.default_key_path)
    key_file: str = ""


def _bad(text: str, why: str) -> HapticlabError:
    return HapticlabError(f"--device {text!r} is not allowed: {why}; use {ALLOWED}")


def parse_device_url(text: str, key_file=None) -> DeviceURL:
    """Check a device URL's form (not whether the device answers); ``key_file`` (a path)
    is the UDP server's key file, refused for any other device."""
    url = _parse(text)
    if key_file is None or str(key_file) == "":
        return url
    if url.scheme != "udp":
        raise HapticlabError(f"--key-file = {str(key_file)!r} is not allowed with --device "
                             f"{text!r}: a key file is for udp://HOST:PORT devices only")
    return DeviceURL(url.text, url.scheme, url.host, url.port, url.path, str(key_file))


def _parse(text: str) -> DeviceURL:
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
    """Refuse at once what can be told without opening the device: a missing serial path;
    a UDP server's key file that is missing or that others may read."""
    if url.scheme == "serial" and not os.path.exists(url.path):
        raise HapticlabError(
            f"serial:{url.path}: no such device (is the board plugged in? on Linux it is "
            "usually /dev/ttyACM0 or /dev/ttyUSB0)")
    if url.scheme == "udp":
        from .udp import load_key

        load_key(url.text, url.port, url.key_file or None)


def _sim(url: DeviceURL, scenario, period: float) -> Driver:
    from ..sim_device import SimDevice
    from .sim import SimDriver

    sim = scenario.simulation
    device = SimDevice(scenario.device, scenario.operator, period, sim.substeps, sim.seed,
                       sim.initial_position)
    return SimDriver(device, 0 if sim.delay is None else sim.delay)


def _udp(url: DeviceURL, scenario, period: float, **driver_kwargs) -> Driver:
    from .udp import UdpDriver

    return UdpDriver(url.host, url.port, period, key_file=url.key_file or None,
                     **driver_kwargs)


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


#: scheme -> ``make(url, scenario, period, **driver_kwargs) -> Driver`` (not yet opened)
DRIVERS: dict[str, Callable[..., Driver]] = {
    "sim": _sim, "udp": _udp, "serial": _serial, "python": _python,
}


def make_driver(url: DeviceURL, scenario, period: float, **driver_kwargs) -> Driver:
    """The driver for ``url`` (not yet opened); ``driver_kwargs`` come from
    :attr:`OrphanGuard.driver_kwargs` (none without a guard)."""
    return DRIVERS[url.scheme](url, scenario, period, **driver_kwargs)


class OrphanGuard(Protocol):
    """What the main process holds to zero the device when the loop's process dies (C2).

    ``pass_fds``: the descriptors the loop's process must inherit;
    ``driver_kwargs``: picklable, for :func:`make_driver` in the loop's process;
    ``zero()``: called in the main process once the loop's process is dead: fast,
    never raises; ``close()``: at the end of the run.
    """

    pass_fds: tuple[int, ...]
    driver_kwargs: dict

    def zero(self) -> None: ...

    def close(self) -> None: ...


def orphan_guard(url: DeviceURL, scenario, period: float) -> OrphanGuard | None:
    """The guard for ``url``, or None where the device needs none.

    * ``udp``: :class:`~.udp.UdpOrphanGuard`: the main process owns the socket and
      sends the zero COMMAND (and BYE) on the dead loop's session, within
      milliseconds, instead of the server's own watchdog a ``watchdog_s`` later.
    * ``serial``: None. When the loop's process dies the kernel closes its port;
      the board emulator sees the hang-up on its pty and zeroes at once, and a
      real board sees its port close (DTR drops) and has its own command timeout.
      The main process could not reach the board anyway: the port is opened
      exclusively by the loop's driver.
    * ``sim``: None: the simulated device lives in the loop's process and dies
      with it; nothing is driven.
    * ``python``: None: nothing is known of an outside driver's link.
    """
    if url.scheme == "udp":
        from .udp import UdpOrphanGuard

        return UdpOrphanGuard(url.host, url.port, url.key_file or None)
    return None
