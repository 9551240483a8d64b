"""The lists of an n-joint scenario that a sweep's or a tune's path may index one entry of,
and the value each holds when the file leaves it out.

A path ``controller.viscous_compensation.1`` sets joint 1's entry of a list. Where the
base scenario writes the list, the entry is set in it. Where the file leaves it to its
default (``None``: derived from the device, or one number meaning every joint), the run
would have no list to index; so the point is first given the list *in use*, the value
the scenario reader and the law themselves derive for that point, and the entry is then
set in it. The other entries are therefore exactly what the run without the axis uses
(``tests/test_sweep_joint_paths.py`` checks that a filled point builds a law whose packed
parameters equal the base law's bit for bit, for every per-joint field of every law).

=====================================  =================================================
list (``SECTION.FIELD``)               the list in use when the file leaves it out
=====================================  =================================================
``controller.FIELD`` (a per-joint      the law's own value, :func:`joint_values`
field of the architecture)
``operator.force`` / ``anchor`` /      the hand's (:class:`hapticlab.operator.TaskSpaceHand`:
``stiffness`` / ``damping``            zeros per task axis)
``simulation.initial_joint_angles``    the scenario's (zeros per joint)
=====================================  =================================================

:func:`joint_values` asks the law (:meth:`hapticlab.controllers.task_law.TaskLaw.joint_values`):
each law answers from its own derivation, the one it packs from, never a formula of this
module's.
"""

from __future__ import annotations

import numpy as np

#: the per-task-axis lists of a hand (:class:`hapticlab.operator.TaskSpaceHand`), which a
#: path may index by the axis's name as well (``operator.force.y``)
HAND_LISTS = ("force", "anchor", "stiffness", "damping")


def joint_values(law, name: str) -> tuple[float, ...] | None:
    """The per-joint field ``name`` of ``law`` as the law uses it, one float per joint
    (the given list, one number spread over every joint, or the default derived from
    the device); None where ``name`` is not a per-joint field of the law."""
    own = getattr(law, "joint_values", None)  # an n-joint law's (TaskLaw.joint_values)
    values = own(name) if callable(own) else None
    if values is None:
        return None
    values = np.asarray(values, dtype=float).reshape(-1)
    if values.size != law.device.dof:
        return None
    return tuple(float(v) for v in values)


def list_in_use(scenario, prefix: tuple) -> tuple[list, str] | None:
    """``(values, what one entry is)``: the list an n-joint ``scenario`` uses at the path
    ``prefix`` (``("controller", "viscous_compensation")``), whether or not its file
    writes it; None where nothing there is a list of numbers a path may index."""
    if len(prefix) != 2 or not all(isinstance(t, str) for t in prefix):
        return None
    section, name = prefix
    if section == "controller":
        values = joint_values(scenario.law, name)
        return None if values is None else (list(values), "joint")
    if section == "operator" and name in HAND_LISTS and scenario.hand is not None:
        return list(getattr(scenario.hand, name)), "task axis"
    if section == "simulation" and name == "initial_joint_angles":
        return list(scenario.initial_joint_angles), "joint"
    return None
