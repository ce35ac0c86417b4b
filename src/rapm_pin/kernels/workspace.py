"""The workspace of the single-sample kernels: one registry of named arrays (issue 25).

Every intermediate of ``online`` and ``plant`` is a field of one numba structref,
``Workspace``, listed once in ``FIELDS`` (name and shape). A kernel takes the workspace as one
argument and reads a quantity by its name (``work.J_theta1``); a new quantity is one line of
``FIELDS``. The arrays are views of one contiguous buffer, carved once at construction
(``new_workspace``); the mechanism (``P``, ``C``), the options and the flags are fields too.

Why a structref: numba unboxes a structref argument as one pointer, an array argument as a new
descriptor each call, so the online call's 19 array arguments (~0.5 ``rnea`` units of
dispatch) become 8. A namedtuple would be unboxed field by field, a jitclass cannot be cached.
"""

from __future__ import annotations

import numpy as np
from numba import types
from numba.core import cgutils
from numba.core.extending import intrinsic
from numba.experimental import structref

from .jit import runtime_kernel

#: Every intermediate: ``(name, shape)``, in the buffer's order. ``B``, ``condyles`` and the
#: weight factor ``L_T`` keep the shapes the kernels were written for (``B`` uses 2 of its 4
#: columns, ``condyles`` 2 of its 6 rows).
FIELDS = (
    # end-effector pose and motion (task.ee_pose, task.ee_rates)
    ("x6", (6,)),
    ("x6_d", (6,)),
    ("x6_dd", (6,)),
    ("t_EE", (6,)),
    ("t_EE_dot", (6,)),
    ("trig", (6,)),
    ("warm", (6,)),  # warm start (Z, gamma, q) of the parasitic solve on quadrics; NaN: none
    ("R", (3, 3)),
    ("E", (3, 3)),
    ("E_dot", (3, 3)),
    ("A", (6, 4)),
    ("Phi_q", (6, 4)),
    ("Phi_q_dot", (6, 4)),
    ("H1", (4, 4)),
    ("H2", (4, 4)),
    # chains (chains.chain_pose, chains.chain_rates)
    ("th", (6,)),
    ("ratio", (6,)),
    ("q_GS", (6,)),
    ("th_d", (6,)),
    ("th_dd", (6,)),
    ("GS", (6, 3)),
    ("r_M", (6, 3)),
    ("SM", (6, 3)),
    ("V_S", (6, 3)),
    ("V_M", (6, 3)),
    ("A_S", (6, 3)),
    ("A_M", (6, 3)),
    ("J_EE", (6, 6)),
    ("J_theta1", (6, 4)),
    # checks (checks.gram, cholesky, cond_below, chain_flags, condyle_flags)
    ("G", (4, 4)),
    ("Lf", (4, 4)),
    ("hi", (4,)),
    ("lo", (4,)),
    ("w", (4,)),
    ("ujs", (6,)),
    ("condyles", (6, 3)),
    # forward kinematics (fk.forward_kinematics) and the task rates
    ("lengths", (6,)),
    ("res", (6,)),
    ("J", (6, 4)),
    ("q_ws", (4,)),
    ("x", (4,)),
    ("zero", (4,)),
    ("pose_last", (4,)),  # the last two poses of inverse_dynamics (NaN: none yet)
    ("pose_before", (4,)),
    ("fk_start", (4,)),  # their extrapolation, the next forward kinematics' start
    # DeNOC (dynamics) and the forward dynamics
    ("c", (6,)),
    ("W", (6,)),
    ("Rr", (4,)),
    ("B", (6, 4)),
    ("M", (4, 4)),
    # distributions (distribution.null_space, hkp_sensitivity, distribute)
    ("M3", (3, 3)),
    ("A_scratch", (6, 4)),
    ("Q", (6, 6)),
    ("W_weights", (6, 6)),
    ("H22", (2, 2)),
    ("Lh", (2, 2)),
    ("Lam", (2, 2)),
    ("C_d", (12, 2)),
    ("D_d", (12, 2)),
    ("N2", (12, 2)),
    ("v6", (6,)),
    ("g2", (2,)),
    ("u12", (12,)),
    ("z2", (2,)),
    ("rhs3", (3,)),
    # friction (issue 16: dynamics.friction_torques, distribution.distribute_friction)
    ("fy", (6,)),
    ("faw", (6,)),
    ("fu", (3,)),
    ("fy2", (2,)),
    ("tau_dyn", (6,)),
    ("tau_friction", (6,)),  # the motor friction part of the last call's torques
    ("Gf", (6, 2)),
    ("Hf", (6, 2)),
    ("Cq", (6, 2)),
    ("Cw", (6, 2)),
    ("L_T", (6, 6)),  # weight factor of the friction search (identity: the minimum norm)
    ("LU", (6, 6)),
    ("fa", (6,)),
    ("u14", (14,)),
    ("C14", (14, 2)),
    ("D14", (14, 2)),
    ("piv", (6,)),
    # the lean plant with friction (plant.forward_dynamics_friction, plant.friction_record)
    ("plant_rows", (6, 6)),  # theta, theta_d, motor friction, torques after it, a probe's, y
    ("plant_g", (6, 2)),
    ("plant_h", (6, 2)),
    ("plant_Lm", (4, 4)),
    ("plant_dqdd", (2, 4)),
    ("plant_v4", (4,)),
    ("plant_n2", (3, 2)),
    ("plant_D", (2, 2)),  # the change of the normal forces per unit |N_k| (ambiguity check)
    ("plant_u", (3,)),
)

#: Fields set from the arguments of ``new_workspace``, before ``FIELDS``.
INPUTS = ("P", "C", "opts", "flags")

#: The fields that start as NaN (no warm start, no pose history yet); the rest start at 0.
NAN_FIELDS = ("warm", "pose_last", "pose_before")

#: Floats between the starts of two fields in the buffer (one 64-byte cache line).
_ALIGN = 8


@structref.register
class WorkspaceType(types.StructRef):
    """The numba type of ``Workspace`` (its fields: ``INPUTS`` then ``FIELDS``)."""

    def preprocess_fields(self, fields):
        """Drop literal types (numba's structref recipe).

        Args:
            fields: ``(name, numba type)`` pairs.

        Returns:
            The pairs with non-literal types.
        """
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class Workspace(structref.StructRefProxy):
    """The workspace as seen from Python: pass it to the kernels; ``arrays`` maps names to views.

    Attributes:
        arrays: every field by name (``INPUTS`` and ``FIELDS``), numpy views of the buffer the
            kernels write (for options set once, e.g. ``W_weights``, and results such as
            ``tau_friction``).
    """


structref.define_boxing(WorkspaceType, Workspace)


@intrinsic
def _assemble(typingctx, values):
    """A new ``WorkspaceType`` holding the arrays of the tuple ``values`` (field order)."""
    names = INPUTS + tuple(name for name, _ in FIELDS)
    inst_type = WorkspaceType(list(zip(names, values.types)))

    def codegen(context, builder, signature, args):
        from numba.experimental.jitclass.base import imp_dtor

        model = context.data_model_manager[inst_type.get_data_type()]
        alloc_type = model.get_value_type()
        meminfo = context.nrt.meminfo_alloc_dtor(
            builder,
            context.get_constant(types.uintp, context.get_abi_sizeof(alloc_type)),
            imp_dtor(context, builder.module, inst_type),
        )
        data_pointer = builder.bitcast(
            context.nrt.meminfo_data(builder, meminfo), alloc_type.as_pointer()
        )
        builder.store(cgutils.get_null_value(alloc_type), data_pointer)
        data = cgutils.create_struct_proxy(inst_type.get_data_type())(
            context, builder, ref=data_pointer
        )
        for k, name in enumerate(names):
            value = builder.extract_value(args[0], k)
            context.nrt.incref(builder, values.types[k], value)
            setattr(data, name, value)
        inst = context.make_helper(builder, inst_type)
        inst.meminfo = meminfo
        return inst._getvalue()

    return inst_type(values), codegen


@runtime_kernel
def _new(values):
    """The structref of the arrays ``values`` (``INPUTS`` then ``FIELDS``, in order)."""
    return _assemble(values)


def new_workspace(P: np.ndarray, C: np.ndarray, opts: np.ndarray, flags: np.ndarray) -> Workspace:
    """A workspace for the kernels of ``online`` and ``plant``, every field preallocated.

    Args:
        P: the packed end-effector constants ``(N_P,)`` (``params.pack``).
        C: the packed chain constants ``(6, N_COL)``.
        opts: the options ``(online.N_OPT,)`` (read by the kernels each call: edit in place).
        flags: the chain flags ``(6,)`` (int64).

    Returns:
        The ``Workspace``; its ``arrays`` are zeros, NaN for ``NAN_FIELDS`` and the identity for
        ``L_T``.
    """
    offsets, size = [], 0
    for _, shape in FIELDS:
        offsets.append(size)
        n = int(np.prod(shape))
        size += -(-n // _ALIGN) * _ALIGN
    buffer = np.zeros(size)
    arrays = {"P": P, "C": C, "opts": opts, "flags": flags}
    for (name, shape), start in zip(FIELDS, offsets, strict=True):
        arrays[name] = buffer[start : start + int(np.prod(shape))].reshape(shape)
    for name in NAN_FIELDS:
        arrays[name][:] = np.nan
    arrays["L_T"][:] = np.eye(6)
    work = _new(tuple(arrays[name] for name in INPUTS + tuple(n for n, _ in FIELDS)))
    work.arrays = arrays
    return work
