"""The engine room: sampled-data simulation of a device under a controller.

The public names (:func:`simulate`, :class:`Simulation`, :class:`SimulationResult`) are
imported on first use: a process that needs only a piece of the engine (the live loop
takes :mod:`.setup`'s sensor parameters, the simulated device the n-joint period) does
not load the offline engine's compiled loop with it (``import
hapticlab.runtime.loop`` paid 0.5 s of CPU for it, issue 20).

``hapticlab.engine.simulate`` stays the function, as it was when this package imported
it eagerly: importing the submodule of that name would otherwise bind the module over it
(the import system sets a package's attribute to each submodule it loads), so the package
keeps the function there (:class:`_Engine`).
"""

import sys
import types

__all__ = ["Simulation", "SimulationResult", "simulate"]

#: public name -> the submodule that defines it
_PUBLIC = {"Simulation": "simulation", "SimulationResult": "result", "simulate": "simulate"}


def __getattr__(name: str):
    if name in _PUBLIC:
        from importlib import import_module

        value = getattr(import_module(f"{__name__}.{_PUBLIC[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_PUBLIC))


class _Engine(types.ModuleType):
    """This package's module type: binding the submodule ``simulate`` binds its function."""

    def __setattr__(self, name, value):
        if name == "simulate" and isinstance(value, types.ModuleType):
            value = value.simulate
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Engine
