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

:func:`joint_values` asks the law first (a law that declares ``joint_values(name)``
answers for itself); otherwise it calls the law's own derivation: the impedance
family's :meth:`~hapticlab.controllers.task_impedance_family.TaskImpedanceArchitecture.friction`,
``coulomb``, ``band`` and ``back_emf``; the observer's ``Params.nominal(device)``; and the
adaptive law's packed joint rows (:data:`~hapticlab.controllers.task_robust_laws.ADAPTIVE_JOINT`,
read by name): never a formula of its own.
"""

from __future__ import annotations

import numpy as np

#: the per-task-axis lists of a hand (:class:`hapticlab.operator.TaskSpaceHand`), which a
#: path may index by the axis's name as well (``operator.force.y``)
HAND_LISTS = ("force", "anchor", "stiffness", "damping")


def _impedance(law, name: str):
    getters = {"viscous_compensation": lambda: law.friction()["viscous"],
               "coulomb_compensation": law.coulomb, "velocity_band": law.band,
               "back_emf_compensation": law.back_emf}
    field = _declared(law.Params, name)
    if field is None or not field.metadata.get("per_joint") or name not in getters:
        return None
    return getters[name]()


def _observer(law, name: str):
    from ..controllers.task_joint_common import per_joint

    if name == "nominal_posture":
        # the posture the law's nominal inertia is taken at: None is home, q = 0
        # (task_robust_laws._nominal_diagonal's own call)
        return per_joint(name, law.params.nominal_posture, law.device.dof,
                         np.zeros(law.device.dof), {})
    inertia, damping = law.params.nominal(law.device)
    return {"nominal_inertia": inertia, "nominal_damping": damping}.get(name)


def _adaptive(law, name: str):
    from ..controllers.task_joint_common import per_joint
    from ..controllers.task_law import LAW_PARAMS
    from ..controllers.task_robust_laws import ADAPTIVE_JOINT, ADAPTIVE_PARAMS

    if name == "nominal_posture":
        return per_joint(name, law.params.nominal_posture, law.device.dof,
                         np.zeros(law.device.dof), {})
    n = law.device.dof
    packed = np.ascontiguousarray(law.packed[LAW_PARAMS:])
    rows = np.ascontiguousarray(ADAPTIVE_PARAMS.sized(n=n).view(packed)["joint"])
    joint = ADAPTIVE_JOINT.sized().view(rows)
    estimates = ("initial_inertia", "initial_damping", "initial_coulomb", "initial_offset")
    if name in estimates:  # theta(0) = (inertia, damping, Coulomb, offset)
        return np.asarray(joint["initial_estimate"])[:, estimates.index(name)]
    if name == "velocity_band":
        return np.asarray(joint["velocity_band_rad_per_s"])
    return None


#: the law's own derivation, by the class's registry name's family (the module docstring)
_BY_LAW = {"disturbance-observer-impedance": _observer,
           "adaptive-compensated-impedance": _adaptive}


def _declared(params_cls, name: str):
    import dataclasses

    return next((f for f in dataclasses.fields(params_cls) if f.name == name), None)


def joint_values(law, name: str) -> tuple[float, ...] | None:
    """The per-joint field ``name`` of ``law`` as the law uses it, one float per joint
    (the given list, one number spread over every joint, or the default derived from
    the device); None where ``name`` is not a per-joint field of the law."""
    own = getattr(law, "joint_values", None)
    if callable(own):
        values = own(name)
    elif law.name in _BY_LAW:
        values = _BY_LAW[law.name](law, name)
    else:
        from ..controllers.task_impedance_family import TaskImpedanceArchitecture

        values = _impedance(law, name) if isinstance(law, TaskImpedanceArchitecture) else None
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
