"""Compiled covariance algebra of the look-ahead engine (numba), node by node.

The same steps as :class:`activeslam.lookahead.NumpyAlgebra`, which stays the reference
(a test holds the two equal): predicted robot rows, ``H P⁻`` from the robot and landmark
columns each observation touches, ``S`` and its Cholesky factor, ``V = L⁻¹ H P⁻``, then
either the leaf objective ``w · diag P⁻ − Σ w V²`` or ``P⁺ = P⁻ − VᵀV``. Outputs are
allocated by numpy (so that memory accounting sees them) and filled in place.

The build compiles the three entry points ahead of time, with the types in
:data:`SIGNATURES`, into an extension module that needs no numba at run time (see
:mod:`activeslam._compiled`); without that module numba compiles them on first call (or
loads its on-disk cache). Either way callers pass C-contiguous arrays of exactly these types.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

_F8_1D = types.float64[::1]
_F8_2D = types.float64[:, ::1]
_F8_3D = types.float64[:, :, ::1]
_F8_4D = types.float64[:, :, :, ::1]
_CHILDREN = types.Tuple((types.int64[::1], _F8_3D, _F8_3D, types.boolean[:, ::1], _F8_4D, _F8_4D))
"""``(parent_of, f1, f2, seen, h_robot, h_landmark)`` of a batch of children."""
_NOISES = types.UniTuple(_F8_2D, 2)
"""``(Σ, R)``: motion and sensor noise covariances."""

FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
"""LLVM's fast-math flags of the kernels: every one of ``fastmath=True`` but ``nnan`` and
``ninf``, so that the compiler may reorder and contract the sums yet not assume that no
value is NaN or infinite: a NaN objective stays NaN, which the search's running optimum
(``activeslam.lookahead``) ignores."""

SIGNATURES = {
    "leaf_values": types.void(_F8_3D, _CHILDREN, _NOISES, _F8_1D, _F8_1D),
    "subtree_leaf_values": types.void(_F8_3D, _CHILDREN, _NOISES, _F8_1D, types.int64, types.int64, _F8_1D),
    "child_covariances": types.void(_F8_3D, _CHILDREN, _NOISES, _F8_3D),
}
"""The entry points and the types they are compiled for ahead of time."""


@njit(cache=True, fastmath=FASTMATH)
def _whiten(p, row_of, kids, node, noises, work):  # type: ignore[no-untyped-def]
    """Fill ``robot`` (3 × n) with child ``node``'s predicted robot rows and the first
    ``size`` rows of ``hp`` with ``V``; returns ``size`` (rows of the visible landmarks).

    Row ``i`` of the parent covariance is ``p[row_of[i]]``: the whole matrix with
    ``row_of = 0 … n−1``, or only the rows a node's children read.
    """
    _, all_f1, all_f2, all_seen, all_h_robot, all_h_landmark = kids
    f, f2, seen = all_f1[node], all_f2[node], all_seen[node]
    h_robot, h_landmark = all_h_robot[node], all_h_landmark[node]
    sigma, noise_cov = noises
    robot, hp, s, rows = work
    n = p.shape[1]
    k = h_robot.shape[1]
    q_dim = f2.shape[1]
    for i in range(3):
        for col in range(n):
            robot[i, col] = (
                f[i, 0] * p[row_of[0], col] + f[i, 1] * p[row_of[1], col] + f[i, 2] * p[row_of[2], col]
            )
    for i in range(3):
        t0, t1, t2 = robot[i, 0], robot[i, 1], robot[i, 2]
        for j in range(3):
            noise = 0.0
            for a in range(q_dim):
                for b in range(q_dim):
                    noise += f2[i, a] * sigma[a, b] * f2[j, b]
            robot[i, j] = t0 * f[j, 0] + t1 * f[j, 1] + t2 * f[j, 2] + noise
    visible = 0
    for landmark in range(seen.shape[0]):
        if seen[landmark]:
            rows[visible] = landmark
            visible += 1
    for j in range(visible):
        slot = rows[j]
        row0 = row_of[3 + 2 * slot]
        row1 = row_of[4 + 2 * slot]
        for kk in range(k):
            r = j * k + kk
            a0, a1, a2 = h_robot[slot, kk, 0], h_robot[slot, kk, 1], h_robot[slot, kk, 2]
            b0, b1 = h_landmark[slot, kk, 0], h_landmark[slot, kk, 1]
            for col in range(3):
                l0 = p[row0, 0] * f[col, 0] + p[row0, 1] * f[col, 1] + p[row0, 2] * f[col, 2]
                l1 = p[row1, 0] * f[col, 0] + p[row1, 1] * f[col, 1] + p[row1, 2] * f[col, 2]
                hp[r, col] = a0 * robot[0, col] + a1 * robot[1, col] + a2 * robot[2, col] + b0 * l0 + b1 * l1
            for col in range(3, n):
                hp[r, col] = (
                    a0 * robot[0, col]
                    + a1 * robot[1, col]
                    + a2 * robot[2, col]
                    + b0 * p[row0, col]
                    + b1 * p[row1, col]
                )
    size = visible * k
    for a in range(size):
        for j in range(visible):
            slot = rows[j]
            col0 = 3 + 2 * slot
            for kk in range(k):
                b = j * k + kk
                if b > a:
                    break
                s[a, b] = (
                    hp[a, 0] * h_robot[slot, kk, 0]
                    + hp[a, 1] * h_robot[slot, kk, 1]
                    + hp[a, 2] * h_robot[slot, kk, 2]
                    + hp[a, col0] * h_landmark[slot, kk, 0]
                    + hp[a, col0 + 1] * h_landmark[slot, kk, 1]
                )
    for j in range(visible):
        for a in range(k):
            for b in range(a + 1):
                s[j * k + a, j * k + b] += noise_cov[a, b]
    for j in range(size):
        total = s[j, j]
        for t in range(j):
            total -= s[j, t] * s[j, t]
        s[j, j] = math.sqrt(total)
        for i in range(j + 1, size):
            total = s[i, j]
            for t in range(j):
                total -= s[i, t] * s[j, t]
            s[i, j] = total / s[j, j]
    for a in range(size):
        for b in range(a):
            factor = s[a, b]
            for col in range(n):
                hp[a, col] -= factor * hp[b, col]
        inverse = 1.0 / s[a, a]
        for col in range(n):
            hp[a, col] *= inverse
    return size


@njit(cache=True)
def _workspace(n, kids):  # type: ignore[no-untyped-def]
    """Scratch arrays for nodes of ``n`` states: robot rows, ``V``, ``S`` and slots."""
    landmarks, k = kids[4].shape[1], kids[4].shape[2]
    most = landmarks * k
    return (
        np.empty((3, n)),
        np.empty((most, n)),
        np.empty((most, most)),
        np.empty(landmarks, dtype=np.int64),
    )


@njit(cache=True, fastmath=FASTMATH)
def _leaf_value(p, row_of, diagonal, kids, node, noises, weights, work):  # type: ignore[no-untyped-def]
    """``w · diag(P⁺)`` of one leaf whose parent has rows ``p[row_of]`` and ``diagonal``."""
    size = _whiten(p, row_of, kids, node, noises, work)
    robot, hp = work[0], work[1]
    n = p.shape[1]
    value = 0.0
    for col in range(n):
        value += weights[col] * (robot[col, col] if col < 3 else diagonal[col])
    for a in range(size):
        for col in range(n):
            value -= weights[col] * hp[a, col] * hp[a, col]
    return value


@njit(cache=True, fastmath=FASTMATH)
def leaf_values(covs, kids, noises, weights, out):  # type: ignore[no-untyped-def]
    n = covs.shape[1]
    work = _workspace(n, kids)
    identity = np.arange(n)
    diagonal = np.empty(n)
    parent_of = kids[0]
    for node in range(parent_of.shape[0]):
        p = covs[parent_of[node]]
        for col in range(n):
            diagonal[col] = p[col, col]
        out[node] = _leaf_value(p, identity, diagonal, kids, node, noises, weights, work)


@njit(cache=True, fastmath=FASTMATH)
def _mid_rows(p, identity, kids, node, first_leaf, count, noises, work, row_of, part, diagonal):  # type: ignore[no-untyped-def]
    """Of middle node ``node`` (a child of ``p``; ``identity`` is ``0 … n−1``) only what its
    ``count`` children ``first_leaf …`` read: the robot rows and the rows of the landmarks
    any of them sees, into ``part`` (row ``i`` at ``part[row_of[i]]``), and the whole
    diagonal: ``P⁺[i, :] = P⁻[i, :] − V[:, i]ᵀ V``."""
    n = p.shape[1]
    leaf_seen = kids[3]
    robot, hp = work[0], work[1]
    size = _whiten(p, identity, kids, node, noises, work)
    wanted = 0
    for i in range(n):
        needed = i < 3
        if not needed:
            landmark = (i - 3) // 2
            for leaf in range(first_leaf, first_leaf + count):
                if leaf_seen[leaf, landmark]:
                    needed = True
                    break
        if needed:
            row_of[i] = wanted
            for col in range(n):
                if i < 3:
                    part[wanted, col] = robot[i, col]
                elif col < 3:
                    part[wanted, col] = robot[col, i]
                else:
                    part[wanted, col] = p[i, col]
            for a in range(size):
                factor = hp[a, i]
                for col in range(n):
                    part[wanted, col] -= factor * hp[a, col]
            wanted += 1
        diagonal[i] = robot[i, i] if i < 3 else p[i, i]
        for a in range(size):
            diagonal[i] -= hp[a, i] * hp[a, i]


@njit(cache=True, fastmath=FASTMATH)
def _child_covariance(p, identity, kids, node, noises, work, child):  # type: ignore[no-untyped-def]
    """``P⁺`` of child ``node`` of ``p`` (``identity`` is ``0 … n−1``), into ``child``."""
    n = p.shape[1]
    robot, hp = work[0], work[1]
    size = _whiten(p, identity, kids, node, noises, work)
    for i in range(n):
        for j in range(n):
            child[i, j] = p[i, j]
    for i in range(3):
        for j in range(n):
            child[i, j] = robot[i, j]
            child[j, i] = robot[i, j]
    for a in range(size):
        for i in range(n):
            factor = hp[a, i]
            for j in range(i + 1):
                child[i, j] -= factor * hp[a, j]
    for i in range(n):
        for j in range(i):
            child[j, i] = child[i, j]


@njit(cache=True, fastmath=FASTMATH)
def child_covariances(covs, kids, noises, out):  # type: ignore[no-untyped-def]
    work = _workspace(covs.shape[1], kids)
    identity = np.arange(covs.shape[1])
    parent_of = kids[0]
    for node in range(parent_of.shape[0]):
        _child_covariance(covs[parent_of[node]], identity, kids, node, noises, work, out[node])


@njit(cache=True, fastmath=FASTMATH)
def subtree_leaf_values(covs, kids, noises, weights, count, depth, out):  # type: ignore[no-untyped-def]
    """Leaf objectives of the whole trees of ``depth`` levels below each of ``covs``, in one call.

    ``kids`` holds the children of every level, level after level (all of level 1, then
    all of level 2, …; within a level, by parent, lexicographic): node ``i`` of a level is
    the parent of nodes ``count·i … count·i + count − 1`` of the next. ``out`` gets the
    leaves (the last level) in that order. Depth first, one covariance per level alive:
    the nodes above the last two levels form their whole ``P⁺``, those just above the
    leaves only the rows their children read (:func:`_mid_rows`).
    """
    roots, n = covs.shape[0], covs.shape[1]
    work = _workspace(n, kids)
    identity = np.arange(n)
    diagonal = np.empty(n)
    if depth == 1:
        for leaf in range(roots * count):
            p = covs[leaf // count]
            for col in range(n):
                diagonal[col] = p[col, col]
            out[leaf] = _leaf_value(p, identity, diagonal, kids, leaf, noises, weights, work)
        return
    start = np.zeros(depth + 1, dtype=np.int64)  # index in ``kids`` of each level's first node
    width = roots
    for level in range(1, depth + 1):
        start[level] = start[level - 1] + (width if level > 1 else 0)
        width *= count
    path = np.empty((depth, n, n))  # path[level]: P⁺ of the current node of that level
    formed = np.full(depth, -1, dtype=np.int64)
    row_of = np.zeros(n, dtype=np.int64)
    part = np.empty((n, n))
    span = count ** (depth - 1)  # middle nodes below each root
    for mid in range(roots * span):
        p = covs[mid // span]
        below = span
        for level in range(1, depth - 1):
            below //= count
            index = mid // below
            if formed[level] != index:
                _child_covariance(p, identity, kids, start[level] + index, noises, work, path[level])
                formed[level] = index
            p = path[level]
        first = mid * count
        node = start[depth] + first  # the first leaf's
        above = start[depth - 1] + mid
        _mid_rows(p, identity, kids, above, node, count, noises, work, row_of, part, diagonal)
        for leaf in range(count):
            out[first + leaf] = _leaf_value(part, row_of, diagonal, kids, node + leaf, noises, weights, work)
