"""The controller room: one small module per control architecture."""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING

from ..params import check_choice
from .base import Controller

if TYPE_CHECKING:  # imported on first use, below
    from .current_loop import CurrentLoopDesign, design_current_loop
    from .current_loop_impedance import CurrentLoopImpedance, CurrentLoopParams
    from .open_loop_impedance import OpenLoopImpedance, OpenLoopImpedanceParams
    from .voltage_profile import VoltageProfile, VoltageProfileParams

#: every architecture: its registry name -> (module, class); one line per architecture
_ARCHITECTURES = {
    "open-loop-impedance": ("open_loop_impedance", "OpenLoopImpedance"),
    "current-loop-impedance": ("current_loop_impedance", "CurrentLoopImpedance"),
    "friction-compensated-impedance": ("friction_compensation", "FrictionCompensatedImpedance"),
    "user-contact-compensated-impedance": ("user_contact_compensation",
                                           "UserContactCompensatedImpedance"),
    "gravity-compensated-impedance": ("gravity_compensation", "GravityCompensatedImpedance"),
    "force-feedforward-impedance": ("force_feedforward", "ForceFeedforwardImpedance"),
    "motion-feedback-impedance": ("motion_feedback", "MotionFeedbackImpedance"),
    "hybrid-impedance": ("hybrid", "HybridImpedance"),
    "position-admittance": ("position_admittance", "PositionAdmittance"),
    "hapticmaster-admittance": ("hapticmaster_admittance", "HapticMasterAdmittance"),
    "cobotic-admittance": ("cobotic_admittance", "CoboticAdmittance"),
    "adaptive-compensated-impedance": ("adaptive_compensation", "AdaptiveCompensatedImpedance"),
    "disturbance-observer-impedance": ("disturbance_observer", "DisturbanceObserverImpedance"),
    "lqr-admittance": ("lqr_admittance", "LqrAdmittance"),
    "voltage-profile": ("voltage_profile", "VoltageProfile"),
}


class _Registry(Mapping):
    """``name -> class`` of every architecture, each module imported when its class is
    first asked for.

    Why: importing a module loads its compiled law from the cache (4-20 ms each,
    ``python -X importtime``); a ``simulate`` runs one architecture and should load
    one law. Iterating over the values (``hapticlab architectures``, the tests)
    imports them all.
    """

    def __init__(self, table: dict[str, tuple[str, str]]) -> None:
        self._table = table
        self._classes: dict[str, type[Controller]] = {}

    def __getitem__(self, name: str) -> type[Controller]:
        cls = self._classes.get(name)
        if cls is None:
            module, attr = self._table[name]  # KeyError for an unknown name, as a dict
            cls = getattr(importlib.import_module(f"{__name__}.{module}"), attr)
            if cls.name != name:  # the one line above and the class disagree
                raise RuntimeError(f"architecture {name!r} is registered for {module}.{attr}, "
                                   f"whose name is {cls.name!r}")
            self._classes[name] = cls
        return cls

    def __contains__(self, name: object) -> bool:
        return name in self._table

    def __iter__(self) -> Iterator[str]:
        return iter(self._table)

    def __len__(self) -> int:
        return len(self._table)

    def __repr__(self) -> str:
        return f"REGISTRY({', '.join(self._table)})"


REGISTRY: Mapping[str, type[Controller]] = _Registry(_ARCHITECTURES)

#: names importable from this package without importing every architecture
_LAZY = {
    "CurrentLoopDesign": "current_loop", "design_current_loop": "current_loop",
    "CurrentLoopImpedance": "current_loop_impedance", "CurrentLoopParams":
    "current_loop_impedance", "OpenLoopImpedance": "open_loop_impedance",
    "OpenLoopImpedanceParams": "open_loop_impedance", "VoltageProfile": "voltage_profile",
    "VoltageProfileParams": "voltage_profile",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    for module, attr in _ARCHITECTURES.values():
        if attr == name:
            return getattr(importlib.import_module(f"{__name__}.{module}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: the families of haptic control architectures (thesis section 1.2)
FAMILIES = ("impedance", "admittance", "adaptive", "robust", "optimal")


def describe_architectures() -> list[dict[str, str]]:
    """Name, family, description and thesis figure of every haptic architecture.

    Controllers of other families (the ``excitation`` profile player) are left
    out: they render nothing.
    """
    return [
        {"name": c.name, "family": c.family, "description": c.description, "figure": c.figure}
        for c in REGISTRY.values() if c.family in FAMILIES
    ]


def get_architecture(name: str) -> type[Controller]:
    """The controller class registered as ``name``; a clear error lists the valid names."""
    return REGISTRY[check_choice("controller.architecture", name, REGISTRY)]


__all__ = [
    "REGISTRY", "Controller", "CurrentLoopDesign", "CurrentLoopImpedance", "CurrentLoopParams",
    "OpenLoopImpedance", "OpenLoopImpedanceParams", "VoltageProfile", "VoltageProfileParams",
    "FAMILIES", "describe_architectures", "design_current_loop", "get_architecture",
]
