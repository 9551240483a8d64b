"""The n-joint laws by architecture name: what an n-joint scenario's
``controller.architecture`` may name.

Each module named in :data:`TASK_LAW_MODULES` (inside :mod:`hapticlab.controllers`)
defines ``TASK_LAWS = (Class, ...)``, its :class:`.task_law.TaskLaw` subclasses; the
registry imports those modules (a declared tuple, not a scan) and keys their classes by
``name``. A name declared twice is an error, said in one line. The 1-DoF registry
(:mod:`hapticlab.controllers`) is separate: an n-joint law is the n-joint *form* of the
1-DoF architecture of the same name.
"""

from __future__ import annotations

import importlib

from ..errors import ParameterError
from .task_law import TaskLaw

#: the modules of :mod:`hapticlab.controllers` that define ``TASK_LAWS``
TASK_LAW_MODULES = ("task_impedance",)


def task_laws() -> dict[str, type[TaskLaw]]:
    """Every n-joint law, ``{name: class}``, in the order the modules declare them."""
    laws: dict[str, type[TaskLaw]] = {}
    for module_name in TASK_LAW_MODULES:
        module = importlib.import_module(f"{__package__}.{module_name}")
        for cls in module.TASK_LAWS:
            if not (isinstance(cls, type) and issubclass(cls, TaskLaw)):
                raise TypeError(f"hapticlab.controllers.{module_name}.TASK_LAWS holds "
                                f"{cls!r}, which is not a TaskLaw subclass")
            if cls.name in laws:
                raise TypeError(f"n-joint architecture {cls.name!r} is declared twice "
                                f"(hapticlab.controllers.{module_name} and "
                                f"{laws[cls.name].__module__})")
            laws[cls.name] = cls
    return laws


def get_task_law(name, field: str = "controller.architecture") -> type[TaskLaw]:
    """The n-joint law named ``name``; a :class:`ParameterError` naming ``field`` and the
    n-DoF architectures otherwise."""
    laws = task_laws()
    if not isinstance(name, str) or name not in laws:
        raise ParameterError(f"{field} = {name!r} is not allowed for an n-joint device: the "
                             f"n-DoF architectures are {', '.join(laws)}")
    return laws[name]
