"""The n-joint plant's exact method: when it applies, and each joint's linear model.

A mechanism that declares itself ``linear`` (:attr:`hapticlab.mechanism.slider.Slider.
linear`: ``M`` constant, ``c = 0``, ``g`` constant, ``x = f(0) + J q`` with ``J``
constant) and is *decoupled* (``M`` with the rotors diagonal, no coupled limit, the
hand's ``J^T K J`` and ``J^T B J`` diagonal; one joint always is) splits into ``n``
independent linear drives. Joint ``j``, state ``[q_j, qd_j, i_j]``, inputs ``w = [u_j,
F_j]``::

    m_j qdd = k_t r i - (b_j + B_q,jj) qd - K_q,jj q + F_j,     m_j = M_jj + J_rotor r^2
    L di/dt = u - R i - k_e r qd

    A = [[0, 1, 0], [-K_q,jj / m_j, -(b_j + B_q,jj) / m_j, k_t r / m_j], [0, -k_e r / L, -R / L]]
    B = [[0, 0], [0, 1 / m_j], [1 / L, 0]]

the 1-DoF device's ``(A, B)`` (:meth:`hapticlab.device.device.Device.linear_model`) in
joint units, the task-space hand :class:`hapticlab.operator.TaskSpaceHand`'s ``F_hand =
force(t) + K (anchor(t) - x) + B (anchor'(t) - v)`` at the joints through ``x = f(0) + J
q``::

    J^T F_hand = J^T (force + K (anchor - f(0)) + B anchor') - K_q q - B_q qd,
    K_q = J^T K J,  B_q = J^T B J

so its stiffness and damping are in ``A`` (exact, as the 1-DoF engine takes the hand's
``k_h`` and ``b_h``) and only the rest is held: the n-joint tick passes ``tau(t) = J^T
(force + K (anchor - f(0)) + B anchor')`` at every sub-step boundary, first-order held
between them (:mod:`hapticlab.engine.articulated_tick`; one value for a hand that
holds), as the 1-DoF engine holds its ``F_ref = k x_h + b xdot_h``; and the
plant adds gravity's ``-g_j`` (``g`` the holding torque) as the 1-DoF plant adds its
weight. :func:`exact_coefficients` discretises each joint over one sub-step ``h`` with
the 1-DoF set-up's code (:func:`hapticlab.engine.discretize.first_order_hold`,
:func:`hapticlab.engine.port_work.port_work_gramian`; ``G`` for the joint's torque per
ampere ``k_t r``, so its work is ``int k_t r i qd dt``) and writes the model tuple of
:func:`hapticlab.engine.linear_plant.model_of` (the 1-DoF plant parameters in joint
units: friction torques, the Stribeck speed in rad/s, the limits in rad) into the
exact columns of the n-joint coefficient table.

The method's choice (:func:`resolve_method`): ``exact`` where it applies unless the
caller names another (``method="rk4"`` etc., ``[simulation] method = "rk4"`` in a
scenario), ``rk4`` elsewhere; ``exact`` named for a device where it does not apply is
refused in one line naming ``simulation.method``.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..params import check_choice
from . import articulated_plant as ap
from .discretize import first_order_hold
from .linear_plant import model_of
from .plant_layout import PLANT_PARAMS
from .port_work import port_work_gramian
from .setup import NO_WORK

_PLANT = PLANT_PARAMS.sized(n=1)
#: the kernel's reader of the 1-DoF arrays, in Python (no compile for a set-up): one
#: definition of the model tuple's order for both engines
_model_of = getattr(model_of, "py_func", model_of)


def _hand_matrices(hand, task: int) -> tuple[np.ndarray, np.ndarray]:
    """The hand's diagonal ``K`` and ``B`` (task x task); zeros without a hand."""
    if hand is None:
        return np.zeros((task, task)), np.zeros((task, task))
    return np.diag(np.asarray(hand.stiffness, dtype=float)), np.diag(
        np.asarray(hand.damping, dtype=float))


def _off_diagonal(matrix: np.ndarray) -> bool:
    return bool(np.any(matrix - np.diag(np.diag(matrix)) != 0.0))


def exact_refusal(device, hand=None, q0=None) -> str | None:
    """Why the exact method does not apply to ``device`` held by ``hand`` (one clause), or
    None where it does (the module's docstring)."""
    mechanism = device.mechanism
    kind = type(mechanism).__name__
    if not getattr(mechanism, "linear", False):
        return (f"device {device.name!r} has a nonlinear mechanism ({kind}: its M, c or g "
                "change with the posture)")
    q = np.zeros(device.dof) if q0 is None else np.asarray(q0, dtype=float)
    if _off_diagonal(device.mass_matrix(q)):
        return f"device {device.name!r}'s mass matrix couples its joints ({kind})"
    if len(device.coupled_limits):
        return f"device {device.name!r} has coupled joint limits"
    J = device.jacobian(q)
    K, B = _hand_matrices(hand, device.task_dim)
    if _off_diagonal(J.T @ K @ J) or _off_diagonal(J.T @ B @ J):
        return "the hand's stiffness or damping couples the joints (J^T K J not diagonal)"
    return None


def resolve_method(device, hand=None, method: str | None = None, q0=None) -> str:
    """The integrator of a run: ``method`` checked (one of
    :data:`hapticlab.engine.articulated_plant.METHODS`), or, where it is None, ``exact``
    for a device it applies to and ``rk4`` otherwise. ``exact`` where it does not apply
    is refused, naming the field."""
    if method is None:
        return "rk4" if exact_refusal(device, hand, q0) else "exact"
    method = check_choice("simulation.method", method, ap.METHODS)
    if method == "exact":
        why = exact_refusal(device, hand, q0)
        if why:
            raise ParameterError(
                f"simulation.method = 'exact' is not allowed: {why}; the exact zero-order "
                "hold needs a linear, decoupled mechanism; use rk4, etd4, etd2 or split")
    return method


def _device_terms(device, hand, q0=None, joint_p=None) -> tuple:
    """What every joint's model reads of the device and the hand, made once a set-up: the
    joint table, ``M(q0)``, ``J(q0)``, ``g(q0)``, the hand's ``J^T K J`` and ``J^T B J``
    (each device call and the joint table's packing were made once a joint, and more:
    ~0.1 ms of a 1-DoF route's set-up); ``joint_p``: the device's joint table where the
    caller has made it (:func:`hapticlab.engine.articulated_plant.device_joint_table`)."""
    q = np.zeros(device.dof) if q0 is None else np.asarray(q0, dtype=float)
    J = device.jacobian(q)
    K, B = _hand_matrices(hand, device.task_dim)
    return (ap.device_joint_table(device) if joint_p is None else joint_p,
            device.mass_matrix(q), J, device.gravity_torque(q), J.T @ K @ J, J.T @ B @ J)


def _linear_model(terms, j: int, locked: bool) -> tuple[np.ndarray, np.ndarray]:
    """:func:`joint_linear_model` from :func:`_device_terms`' ``terms``."""
    table, M, _J, _g, K_q, B_q = terms
    joint = table[j]
    m = M[j, j]
    k_q = K_q[j, j]
    b_q = B_q[j, j]
    r = joint[ap.J_RATIO]
    L, R = joint[ap.J_L], joint[ap.J_R]
    A = np.zeros((3, 3))
    B = np.zeros((3, 2))
    A[2, 2] = -R / L
    B[2, 0] = 1.0 / L
    if locked:
        return A, B
    A[0, 1] = 1.0
    A[1, 0] = -k_q / m
    A[1, 1] = -(joint[ap.J_DAMPING] + b_q) / m
    A[1, 2] = joint[ap.J_KT] * r / m
    A[2, 1] = -joint[ap.J_KE] * r / L
    B[1, 1] = 1.0 / m
    return A, B


def joint_linear_model(device, hand, j: int, q0=None,
                       locked: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Joint ``j``'s continuous ``(A, B)`` of ``z' = A z + B [u, F]``, ``z = [q, qd, i]``,
    the hand's ``K_q,jj`` and ``B_q,jj`` in it (the module's docstring). ``locked``: the
    rotor clamped (``q`` and ``qd`` stay 0; only ``L di/dt = u - R i`` is left), as
    :meth:`hapticlab.device.device.Device.linear_model` clamps a locked 1-DoF device."""
    return _linear_model(_device_terms(device, hand, q0), j, locked)


def _plant_parameters(terms, j: int, locked: bool) -> np.ndarray:
    """:func:`joint_plant_parameters` from :func:`_device_terms`' ``terms``."""
    table, _M, _J, g, K_q, B_q = terms
    joint = table[j]
    return _PLANT.pack(
        gravity_N=0.0 if locked else -float(g[j]),
        coulomb_friction_N=joint[ap.J_COULOMB],
        static_friction_N=joint[ap.J_STATIC],
        stribeck_velocity_m_per_s=joint[ap.J_STRIBECK],
        supply_V=joint[ap.J_SUPPLY],
        max_current_A=joint[ap.J_IMAX],
        hand_stiffness_N_per_m=0.0 if locked else K_q[j, j],
        hand_damping_N_s_per_m=0.0 if locked else B_q[j, j],
        locked=1.0 if locked else 0.0,
        lower_end_stop_m=joint[ap.J_LOWER],
        upper_end_stop_m=joint[ap.J_UPPER],
        force_ramp_time_s=0.0)


def joint_plant_parameters(device, hand, j: int, q0=None, locked: bool = False) -> np.ndarray:
    """Joint ``j``'s packed 1-DoF plant parameters (:data:`hapticlab.engine.plant_layout.
    PLANT_PARAMS`) in joint units: the weight along ``+q`` is ``-g_j`` (N m), friction
    torques, the Stribeck speed (rad/s), the joint limits (rad), the hand's ``K_q,jj``
    and ``B_q,jj`` (for the record: the plant reads them from ``A``). ``locked``: the
    1-DoF rule (:func:`hapticlab.engine.plant_layout.pack_plant_parameters`): no weight,
    no hand, and the locked flag, which skips dry friction."""
    return _plant_parameters(_device_terms(device, hand, q0), j, locked)


def _flat(model) -> list[float]:
    """The model tuple of :func:`model_of`, flat, in its order."""
    params, transition, (track, *rows) = model
    return [*params, *transition, track, *(g for row in rows for g in row)]


def exact_coefficients(device, hand, period: float, substeps: int, coef: np.ndarray,
                       q0=None, port_work: bool = False, locked: bool = False,
                       joint_p=None) -> None:
    """Write each joint's exact model for the sub-step ``period / substeps`` into
    ``coef``'s exact columns (:data:`hapticlab.engine.articulated_plant.C_EXACT` on;
    ``coef`` is :data:`~hapticlab.engine.articulated_plant.COEF_SIZE` wide), with its
    port-work form where ``port_work`` (else the period's work is 0), clamped where
    ``locked`` (:func:`joint_linear_model`). A discretisation that is not finite is
    refused. ``joint_p``: the device's joint table, where the caller has it."""
    h = period / substeps
    terms = _device_terms(device, hand, q0, joint_p)
    for j in range(device.dof):
        A, B = _linear_model(terms, j, locked)
        phi, g0, g1 = first_order_hold(A, B, h)
        if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(g0))
                and np.all(np.isfinite(g1))):
            raise ParameterError(
                f"joint {j}'s discretization over one sub-step is not finite: a stiffness or "
                "damping is too large for the sub-step (lower it, or raise simulation.substeps)")
        joint = terms[0][j]
        gram = (port_work_gramian(A, B, joint[ap.J_KT] * joint[ap.J_RATIO], h) if port_work
                else NO_WORK)
        model = _model_of(_plant_parameters(terms, j, locked), phi, g0, g1, gram)
        coef[j, ap.C_EXACT:ap.COEF_SIZE] = _flat(model)
