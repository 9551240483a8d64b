"""The device room: plant, drive and sensors of a 1-DoF haptic interface."""

from .amplifier import PwmAmplifier
from .device import STANDARD_GRAVITY, Device, Load, SampleClock
from .end_stops import EndStops
from .friction import Friction
from .motor import DCMotor
from .sensors import CurrentSensor, Encoder, ForceSensor
from .transmission import BallScrew, Capstan

__all__ = [
    "BallScrew", "Capstan", "CurrentSensor", "DCMotor", "DEFAULT_PRESET", "Device", "Encoder",
    "EndStops", "ForceSensor", "Friction", "Load", "PRESETS", "PwmAmplifier", "STANDARD_GRAVITY",
    "SampleClock", "get_preset",
]


def __getattr__(name: str):
    # the presets, imported on first use: they import every mechanism's compiled kernels
    # (the Falcon's delta, the PHANTOM's, the five-bar's: 0.07 s, and compiled on a cold
    # cache), which a process handed a device (the live loop, the device server's
    # device) never runs
    if name in ("DEFAULT_PRESET", "PRESETS", "get_preset"):
        from . import presets

        value = getattr(presets, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
