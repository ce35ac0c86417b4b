"""The arithmetic of the Pinocchio layer's point rows on Pinocchio's outputs, compiled.

``rapm_pin.closed_loop.points`` reads, per sample, the world Jacobian ``data.J`` (and ``data.dJ``)
and the placements ``data.oMi`` of the frames' parent joints; these kernels turn them into the
frames' positions, the point rows' Jacobians and the joints' and points' motions, looping over
the samples (the formulas are those of ``closed_loop.points``' docstrings). They know nothing of
the mechanism: the kinematics stay Pinocchio's.

Layouts:

- a placement is a row of 12, Pinocchio's own memory layout of an ``SE3``: the rotation column
  by column (``R[r, c]`` at ``3 c + r``), then the translation (at ``9 + r``);
- a support is a compressed list: the velocity columns of item ``i`` are
  ``index[start[i]:start[i + 1]]``.

Every kernel writes into arrays it is given and allocates nothing (``jit.kernel``).
"""

from __future__ import annotations

from .jit import kernel


@kernel
def frame_positions(O, placement_of, local, P):
    """World positions of frame origins, ``p = R l + t``.

    Args:
        O: ``(N, n_placements, 12)`` joint placements (module layout).
        placement_of: ``(n_frames,)`` the row of ``O`` of each frame's parent joint.
        local: ``(n_frames, 3)`` the frames' origins in their joint's axes.
        P: ``(N, n_frames, 3)`` out: the positions (m).
    """
    for n in range(O.shape[0]):
        for f in range(placement_of.size):
            j = placement_of[f]
            x, y, z = local[f, 0], local[f, 1], local[f, 2]
            for r in range(3):
                P[n, f, r] = (O[n, j, r] * x + O[n, j, 3 + r] * y + O[n, j, 6 + r] * z) + O[
                    n, j, 9 + r
                ]


@kernel
def point_rows(J, P, first, second, weights, joint_of, start, index, out):
    """Rows ``w . (J_p1 - J_p2)`` of frame origins' linear Jacobians (world axes).

    ``w . p_dot = (w; p x w) . J_j v`` (``closed_loop.points.FramePoints.weighted_jacobians``), on
    the support columns of the frame's parent joint ``j``; zero elsewhere.

    Args:
        J: ``(N, 6, nv)`` world Jacobians ``data.J``.
        P: ``(N, n_frames, 3)`` the frames' positions.
        first: ``(r,)`` each row's frame ``p1``.
        second: ``(r,)`` each row's frame ``p2``, or ``-1`` (no second term).
        weights: ``(1, r, 3)`` the vector ``w`` of each row, or ``(N, r, 3)`` per sample.
        joint_of: ``(n_frames,)`` each frame's parent joint (the supports' item).
        start: ``(n_joints + 1,)`` the joints' supports (module layout).
        index: the supports' velocity columns.
        out: ``(N, r, nv)`` out: the rows.
    """
    nv = J.shape[2]
    per_sample = weights.shape[0] > 1
    for n in range(J.shape[0]):
        s = n if per_sample else 0
        for i in range(first.size):
            for c in range(nv):
                out[n, i, c] = 0.0
            w0, w1, w2 = weights[s, i, 0], weights[s, i, 1], weights[s, i, 2]
            _add_point_row(J, P, n, first[i], w0, w1, w2, 1.0, joint_of, start, index, out, i)
            if second[i] >= 0:
                _add_point_row(J, P, n, second[i], w0, w1, w2, -1.0, joint_of, start, index, out, i)


@kernel
def _add_point_row(J, P, n, f, w0, w1, w2, sign, joint_of, start, index, out, i):
    """``out[n, i] += sign (w; p_f x w) . J_j`` on the support of frame ``f``'s joint ``j``."""
    p0, p1, p2 = P[n, f, 0], P[n, f, 1], P[n, f, 2]
    m0, m1, m2 = p1 * w2 - p2 * w1, p2 * w0 - p0 * w2, p0 * w1 - p1 * w0
    j = joint_of[f]
    for k in range(start[j], start[j + 1]):
        c = index[k]
        row = w0 * J[n, 0, c] + w1 * J[n, 1, c] + w2 * J[n, 2, c]
        row += m0 * J[n, 3, c] + m1 * J[n, 4, c] + m2 * J[n, 5, c]
        out[n, i, c] += sign * row


@kernel
def joint_motions(J, v, column_start, column_index, start, index, work, twist, acc):
    """Twists and accelerations at ``a = 0`` of joints from ``J`` alone (Pinocchio's ``dJ``).

    With ``c_k = J_k v_k``, ``o_v_i = sum_{k in support(i)} c_k`` (the column's joint's velocity)
    and the column rate ``o_v_i x c_i`` (spatial motion cross product), what
    ``computeJointJacobiansTimeVariation`` puts in ``dJ`` times ``v``:
    ``twist_j = sum_{i in support(j)} c_i``, ``acc_j = sum_{i in support(j)} o_v_i x c_i``.

    Args:
        J: ``(N, 6, nv)`` world Jacobians ``data.J``.
        v: ``(N, nv)`` velocities.
        column_start: ``(nv + 1,)`` the support of each velocity column's joint (module layout).
        column_index: its velocity columns.
        start: ``(n_joints + 1,)`` the supports of the joints asked for.
        index: their velocity columns.
        work: ``(2, 6, nv)`` scratch (``c`` and the column rates).
        twist: ``(N, n_joints, 6)`` out: ``(v_j; w_j)`` (world axes, at the world origin).
        acc: ``(N, n_joints, 6)`` out: ``(a_j; alpha_j) = dJ_j v``.
    """
    nv = J.shape[2]
    for n in range(J.shape[0]):
        for k in range(nv):
            for r in range(6):
                work[0, r, k] = J[n, r, k] * v[n, k]
        for i in range(nv):
            b0 = b1 = b2 = b3 = b4 = b5 = 0.0
            for s in range(column_start[i], column_start[i + 1]):
                k = column_index[s]
                b0 += work[0, 0, k]
                b1 += work[0, 1, k]
                b2 += work[0, 2, k]
                b3 += work[0, 3, k]
                b4 += work[0, 4, k]
                b5 += work[0, 5, k]
            l0, l1, l2 = work[0, 0, i], work[0, 1, i], work[0, 2, i]
            a0, a1, a2 = work[0, 3, i], work[0, 4, i], work[0, 5, i]
            # (b_lin; b_ang) x (l; a) = (b_ang x l + b_lin x a; b_ang x a)
            work[1, 0, i] = (b4 * l2 - b5 * l1) + (b1 * a2 - b2 * a1)
            work[1, 1, i] = (b5 * l0 - b3 * l2) + (b2 * a0 - b0 * a2)
            work[1, 2, i] = (b3 * l1 - b4 * l0) + (b0 * a1 - b1 * a0)
            work[1, 3, i] = b4 * a2 - b5 * a1
            work[1, 4, i] = b5 * a0 - b3 * a2
            work[1, 5, i] = b3 * a1 - b4 * a0
        for j in range(start.size - 1):
            for r in range(6):
                t = a = 0.0
                for s in range(start[j], start[j + 1]):
                    t += work[0, r, index[s]]
                    a += work[1, r, index[s]]
                twist[n, j, r] = t
                acc[n, j, r] = a


@kernel
def joint_motions_from_rates(J, dJ, v, start, index, twist, acc):
    """Twists ``J_j v`` and accelerations ``dJ_j v`` of joints from Pinocchio's ``dJ``.

    Args:
        J: ``(N, 6, nv)`` world Jacobians ``data.J``.
        dJ: ``(N, 6, nv)`` their time variations ``data.dJ``.
        v: ``(N, nv)`` velocities.
        start: ``(n_joints + 1,)`` the joints' supports (module layout).
        index: their velocity columns.
        twist: ``(N, n_joints, 6)`` out: ``(v_j; w_j)``.
        acc: ``(N, n_joints, 6)`` out: ``(a_j; alpha_j)`` at ``a = 0``.
    """
    for n in range(J.shape[0]):
        for j in range(start.size - 1):
            for r in range(6):
                t = a = 0.0
                for s in range(start[j], start[j + 1]):
                    c = index[s]
                    t += J[n, r, c] * v[n, c]
                    a += dJ[n, r, c] * v[n, c]
                twist[n, j, r] = t
                acc[n, j, r] = a


@kernel
def point_motions(twist, acc, joint_of, P, P_dot, P_ddot):
    """``p_dot = v_j + w_j x p`` and ``p_ddot = a_j + alpha_j x p + w_j x p_dot`` of frame origins.

    Args:
        twist: ``(N, n_joints, 6)`` the parent joints' twists (world axes, at the origin).
        acc: ``(N, n_joints, 6)`` their accelerations at ``a = 0``.
        joint_of: ``(n_frames,)`` each frame's parent joint (index into the joints).
        P: ``(N, n_frames, 3)`` the frames' positions.
        P_dot: ``(N, n_frames, 3)`` out: velocities (m/s).
        P_ddot: ``(N, n_frames, 3)`` out: classical accelerations (m/s^2).
    """
    for n in range(P.shape[0]):
        for f in range(joint_of.size):
            j = joint_of[f]
            p0, p1, p2 = P[n, f, 0], P[n, f, 1], P[n, f, 2]
            w0, w1, w2 = twist[n, j, 3], twist[n, j, 4], twist[n, j, 5]
            d0 = twist[n, j, 0] + (w1 * p2 - w2 * p1)
            d1 = twist[n, j, 1] + (w2 * p0 - w0 * p2)
            d2 = twist[n, j, 2] + (w0 * p1 - w1 * p0)
            e0, e1, e2 = acc[n, j, 3], acc[n, j, 4], acc[n, j, 5]
            P_dot[n, f, 0], P_dot[n, f, 1], P_dot[n, f, 2] = d0, d1, d2
            P_ddot[n, f, 0] = acc[n, j, 0] + (e1 * p2 - e2 * p1) + (w1 * d2 - w2 * d1)
            P_ddot[n, f, 1] = acc[n, j, 1] + (e2 * p0 - e0 * p2) + (w2 * d0 - w0 * d2)
            P_ddot[n, f, 2] = acc[n, j, 2] + (e0 * p1 - e1 * p0) + (w0 * d1 - w1 * d0)


@kernel
def point_row_values(X, first, second, planes, normals, offsets, out):
    """Row values from frame vectors: a contact's ``x_1 - x_2``, a plane's ``n . x - offset``.

    Args:
        X: ``(N, n_frames, 3)`` positions or classical accelerations of the frames.
        first: ``(n_contacts,)`` each contact's first frame.
        second: ``(n_contacts,)`` its second frame.
        planes: ``(n_planes,)`` each plane's frame.
        normals: ``(n_planes, 3)`` the planes' normals.
        offsets: ``(n_planes,)`` subtracted from the plane rows.
        out: ``(N, 3 n_contacts + n_planes)`` out: the contacts' 3 rows each, then the planes'.
    """
    n_contact_rows = 3 * first.size
    for n in range(X.shape[0]):
        for c in range(first.size):
            a, b = first[c], second[c]
            for r in range(3):
                out[n, 3 * c + r] = X[n, a, r] - X[n, b, r]
        for p in range(planes.size):
            f = planes[p]
            x = X[n, f, 0] * normals[p, 0] + X[n, f, 1] * normals[p, 1] + X[n, f, 2] * normals[p, 2]
            out[n, n_contact_rows + p] = x - offsets[p]
