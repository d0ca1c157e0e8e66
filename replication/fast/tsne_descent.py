"""openTSNE's Barnes-Hut gradient descent for 2-D embeddings, compiled whole with numba, giving
the same embedding bit for bit.

Why: the per-batch APC mode fits one t-SNE map per batch, over a thousand small fits in a
CartPole sweep. openTSNE builds its quad tree with a Python constructor and an allocation per
node, traverses it recursively, and updates gains and momentum with some twenty NumPy calls per
iteration on small arrays; here the whole iteration loop runs in one compiled call, the tree in
preallocated flat arrays, laid out in traversal order so that a point's traversal is one forward
scan (`_thread`), and `LANES` neighbouring points (in Z order, `_morton_order`) scan it side by
side, each adding only what its own traversal adds, so that the loop over them has no branch
and runs in vector registers (`_lanes`); the Barnes-Hut criterion is decided from squares where
that is sure (`_sure`). ``benchmarks/tsne_descent_result.md`` gives the ratio per map size.

Exact, not an approximation: every value goes through the same IEEE float64 operations in the same
order as the openTSNE 1.0.4 wheel we pin (``environment.txt``). That wheel is compiled with fused
multiply-adds and reciprocals where its C source has ``a * b + c`` and ``/ s`` in a loop, so this
module fuses exactly there (``_fma``, an LLVM ``llvm.fma`` call, correctly rounded on any CPU) and
multiplies by the same reciprocals; the rest (NumPy's part of the update) is unfused, as NumPy
computes it. The wheel targets x86-64 with AVX2 and FMA and has no runtime dispatch, so openTSNE
itself fuses on every machine it runs on. Which operations the wheel fuses was read from its
machine code and is checked by ``tests/test_tsne_descent.py``: full fits, bitwise against
``openTSNE.TSNE.fit``, on inputs where a single differing rounding would grow into a visible
difference within a few iterations.

Used by `replication.coverage` through `TSNE` (an ``openTSNE.TSNE`` whose embeddings carry a
`BarnesHutDescent` optimizer); `BarnesHutDescent` hands every case it does not cover (other
gradient methods, degrees of freedom, callbacks, gradient clipping, transforms against a reference
embedding, 1-D or 3-D maps) to openTSNE's own ``gradient_descent``.
"""

from __future__ import annotations

import inspect

import numba
import numpy as np
import openTSNE
import scipy.sparse as sp
from numba import types
from numba.extending import intrinsic
from openTSNE.tsne import gradient_descent, kl_divergence_bh

__all__ = ["BarnesHutDescent", "TSNE", "tsne_class"]

EPSILON = float(np.finfo(np.float64).eps)
"""openTSNE's ``EPSILON``: added to every squared distance, to the normalizing sum, and the
tolerance under which a leaf counts as the point itself."""

DUPLICATE_EPS = 1e-6
"""openTSNE's quad tree merges a point into a node whose centre of mass lies within this distance
in every coordinate (``is_duplicate``)."""


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` with one rounding (LLVM's ``llvm.fma.f64``)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return sig, codegen


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _add_mass(com, count, node, p0, p1):
    """openTSNE's ``update_center_of_mass``: ``(com * n + p) * (1 / (n + 1))``, fused."""
    n = count[node]
    inverse = 1.0 / (n + 1)
    com[node, 0] = _fma(com[node, 0], float(n), p0) * inverse
    com[node, 1] = _fma(com[node, 1], float(n), p1) * inverse
    count[node] = n + 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _split(node, used, ctr, com, length, count, leaf, child):
    """Make `node` internal with four empty children at ``used``; openTSNE's ``split_node``."""
    half = length[node] * 0.5
    quarter = half * 0.5
    leaf[node] = False
    child[node] = used
    for k in range(4):
        m = used + k
        ctr[m, 0] = ctr[node, 0] + quarter if k & 1 else ctr[node, 0] - quarter
        ctr[m, 1] = ctr[node, 1] + quarter if k & 2 else ctr[node, 1] - quarter
        com[m, 0] = 0.0
        com[m, 1] = 0.0
        length[m] = half
        count[m] = 0
        leaf[m] = True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _child_for(ctr, child, node, p0, p1):
    return child[node] + (1 if p0 > ctr[node, 0] else 0) + (2 if p1 > ctr[node, 1] else 0)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _build_tree(y, ctr, com, length, count, leaf, child):
    """openTSNE's ``QuadTree(y)`` in flat arrays (node 0 the root, a node's children at
    ``child[node] + 0..3``); returns the number of nodes, or -1 when the arrays are too small."""
    lo0 = hi0 = y[0, 0]
    lo1 = hi1 = y[0, 1]
    for i in range(1, y.shape[0]):
        lo0 = min(lo0, y[i, 0])
        hi0 = max(hi0, y[i, 0])
        lo1 = min(lo1, y[i, 1])
        hi1 = max(hi1, y[i, 1])
    ctr[0, 0] = (hi0 + lo0) / 2
    ctr[0, 1] = (hi1 + lo1) / 2
    side = 0.0
    if hi0 - lo0 > side:
        side = hi0 - lo0
    if hi1 - lo1 > side:
        side = hi1 - lo1
    com[0, 0] = com[0, 1] = 0.0
    length[0], count[0], leaf[0] = side, 0, True
    used = 1
    for i in range(y.shape[0]):
        p0, p1 = y[i, 0], y[i, 1]
        node = 0
        while True:
            duplicate = (abs(com[node, 0] - p0) < DUPLICATE_EPS
                         and abs(com[node, 1] - p1) < DUPLICATE_EPS)
            if (leaf[node] and count[node] == 0) or duplicate:
                _add_mass(com, count, node, p0, p1)
                break
            if leaf[node]:
                if used + 4 > com.shape[0]:
                    return -1
                _split(node, used, ctr, com, length, count, leaf, child)
                used += 4
                q0, q1 = com[node, 0], com[node, 1]
                _add_mass(com, count, _child_for(ctr, child, node, q0, q1), q0, q1)
            _add_mass(com, count, node, p0, p1)
            node = _child_for(ctr, child, node, p0, p1)
    return used


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _thread(com, length, count, leaf, child, stack, order, size, nodes, skip):
    """Lay the tree's non-empty nodes out in the order openTSNE's traversal meets them (depth
    first, children 0..3): row r of `nodes` holds a node's centre of mass, its side length (-1
    for a leaf) and its point count, ``skip[r]`` the row after its subtree. A point's traversal is then
    one forward scan that jumps over every subtree it summarizes, without a stack and in the
    same order of visits. Returns the number of rows."""
    m, top = 0, 0
    stack[0] = 0
    while top >= 0:
        node = stack[top]
        top -= 1
        order[m] = node
        m += 1
        if not leaf[node]:
            for k in range(3, -1, -1):
                if count[child[node] + k] != 0:
                    top += 1
                    stack[top] = child[node] + k
    for r in range(m - 1, -1, -1):  # children come after their parent, so sizes bottom up
        node = order[r]
        size[node] = 1
        if not leaf[node]:
            for k in range(4):
                if count[child[node] + k] != 0:
                    size[node] += size[child[node] + k]
    for r in range(m):
        node = order[r]
        nodes[r, 0] = com[node, 0]
        nodes[r, 1] = com[node, 1]
        nodes[r, 2] = -1.0 if leaf[node] else length[node]
        nodes[r, 3] = float(count[node])
        skip[r] = r + size[node]
    return m


SURE = 1e-9
"""Relative margin within which `_summarizes` decides by openTSNE's own rounded expression; far
outside any rounding error of either form (a few units of 1.1e-16)."""


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sure(squared, bound):
    """Whether ``side^2 < theta^2 distance`` (``squared < bound``) surely holds, and whether it
    surely fails, outside a relative margin of `SURE` (NaN: surely fails, as the expression)."""
    return squared < bound * (1.0 - SURE), not squared <= bound * (1.0 + SURE)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _summarizes(side, distance, theta, theta2):
    """openTSNE's Barnes-Hut criterion ``side / sqrt(distance) < theta`` (theta >= 0), decided
    from squares where they are sure: ``side^2 < theta^2 distance`` is computed with relative
    error below 1e-15, so outside a margin of `SURE` it gives the rounded expression's answer;
    inside it, the rounded expression decides (`tests/test_tsne_descent.py`)."""
    sure, fails = _sure(side * side, theta2 * distance)
    if sure:
        return True
    if fails:
        return False
    return side / np.sqrt(distance) < theta


MAX_ROWS = 2**31 - 1
"""The most tree nodes `_lanes` can address (it keeps rows as int32, for vector width)."""

LANES = 32
"""Points whose traversals `_repulsions` runs side by side (consecutive in Z order): enough for
the lanes' loop to fill vector registers, few enough that neighbours' traversals mostly
coincide (``benchmarks/tsne_phases.py`` times the phase)."""


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _offset(c0, c1, p0, p1):
    """A node's offset from a point and their squared distance (+ `EPSILON`), as openTSNE."""
    d0 = c0 - p0
    d1 = c1 - p1
    distance = EPSILON + d0 * d0
    return d0, d1, distance + d1 * d1


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _keep(take, active, d0, d1, distance, n, after, jump, g0, g1, sum_q, resume):
    """A point's sums ``g0, g1, sum_q`` with a node of `n` points added where it `take`s the
    node (the wheel's fusions: ``sum_q += q * n`` and ``g += (q * q * n) * d`` round once), and
    the row its scan goes on from: the subtree's end if it took the node, the next row if it
    opened it, unchanged while it waits."""
    q = 1.0 / (distance + 1.0)
    coefficient = (q * q) * n
    return (_fma(coefficient, d0, g0) if take else g0,
            _fma(coefficient, d1, g1) if take else g1,
            _fma(q, n, sum_q) if take else sum_q,
            jump if take else (after if active else resume))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _lanes(y, points, nodes, skip, m, theta, gradient, sums, work, resume, pending):
    """The unnormalized repulsive gradient of each of `points` into `gradient`, its sum of q
    into `sums`: openTSNE's ``_estimate_negative_gradient_single`` per point, all of them
    walking the `_thread` layout together.

    A row is visited while any point's own traversal visits it; a point whose traversal is
    inside a summarized subtree waits (``resume``: the row its own scan goes on from). So each
    point adds the same nodes in the same order as its lone scan, with the wheel's fusions
    (``sum_q += q * n`` and ``g += (q * q * n) * (com - y)`` round once), and the loop over
    points has no branch: every point's terms are computed and kept only where its own
    traversal takes them. Nodes the squared criterion leaves unsure (`_summarizes`'s margin)
    are decided afterwards by the rounded expression (`_settle`)."""
    lanes = len(points)
    p0, p1, g0, g1, sq = work
    for l in range(lanes):
        p0[l], p1[l] = y[points[l], 0], y[points[l], 1]
        g0[l] = g1[l] = sq[l] = 0.0
        resume[l] = 0
    theta2 = theta * theta
    r = 0
    while r < m:
        c0, c1, side, n = nodes[r, 0], nodes[r, 1], nodes[r, 2], nodes[r, 3]
        row, after, jump = np.int32(r), np.int32(r + 1), np.int32(skip[r])
        squared, unsure, next_row = side * side, 0, np.int32(m)
        if side < 0:  # a leaf: every point but those it holds adds it
            for l in range(lanes):
                d0, d1, distance = _offset(c0, c1, p0[l], p1[l])
                active = row >= resume[l]
                take = active & (not ((abs(d0) < EPSILON) & (abs(d1) < EPSILON)))
                g0[l], g1[l], sq[l], resume[l] = _keep(take, active, d0, d1, distance, n, after,
                                                       jump, g0[l], g1[l], sq[l], resume[l])
                next_row = min(next_row, resume[l])
        else:
            for l in range(lanes):
                d0, d1, distance = _offset(c0, c1, p0[l], p1[l])
                sure, fails = _sure(squared, theta2 * distance)
                active = row >= resume[l]
                pending[l] = active & (not sure) & (not fails)
                unsure += pending[l]
                g0[l], g1[l], sq[l], resume[l] = _keep(active & sure, active, d0, d1, distance, n,
                                                       after, jump, g0[l], g1[l], sq[l], resume[l])
                next_row = min(next_row, resume[l])
        if unsure:
            next_row = _settle(c0, c1, side, n, jump, theta, m, lanes, work, resume, pending)
        r = next_row
    for l in range(lanes):
        gradient[points[l], 0], gradient[points[l], 1], sums[points[l]] = g0[l], g1[l], sq[l]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _settle(c0, c1, side, n, jump, theta, m, lanes, work, resume, pending):
    """The pending points of `_lanes`' row (left open, nothing added) decided by openTSNE's
    rounded criterion, as `_summarizes` decides inside its margin; returns the next row."""
    p0, p1, g0, g1, sq = work
    next_row = np.int32(m)
    for l in range(lanes):
        if pending[l]:
            d0, d1, distance = _offset(c0, c1, p0[l], p1[l])
            if _summarizes(side, distance, theta, theta * theta):
                g0[l], g1[l], sq[l], resume[l] = _keep(True, True, d0, d1, distance, n, jump,
                                                       jump, g0[l], g1[l], sq[l], resume[l])
        next_row = min(next_row, resume[l])
    return next_row


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _spread(v):
    """The low 16 bits of `v` moved to the even bits (one half of a Morton code)."""
    v &= 0xFFFF
    v = (v | (v << 8)) & 0x00FF00FF
    v = (v | (v << 4)) & 0x0F0F0F0F
    v = (v | (v << 2)) & 0x33333333
    return (v | (v << 1)) & 0x55555555


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _morton_order(y, ctr, length):
    """The points in Z order (a 16-bit Morton code of each position in the tree's root square,
    centre `ctr` and side `length`). Neighbouring points traverse the tree alike, so `_lanes`
    groups them; only the order of whole per-point traversals changes, never a value."""
    lo0, lo1 = ctr[0] - length / 2, ctr[1] - length / 2
    scale = 65535.0 / max(length, 1e-300)
    keys = np.empty(y.shape[0], np.int64)
    for i in range(y.shape[0]):
        a = np.int64(min(max((y[i, 0] - lo0) * scale, 0.0), 65535.0))
        b = np.int64(min(max((y[i, 1] - lo1) * scale, 0.0), 65535.0))
        keys[i] = _spread(a) | (_spread(b) << 1)
    return np.argsort(keys)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _attraction(y, indptr, indices, p, gradient):
    """openTSNE's ``estimate_positive_gradient_nn`` (no error): ``g_i += (q p) (y_i - y_j)``
    fused, over row i's neighbours in CSR order."""
    for i in range(y.shape[0]):
        g0, g1 = gradient[i, 0], gradient[i, 1]
        for k in range(indptr[i], indptr[i + 1]):
            j = indices[k]
            d0 = y[i, 0] - y[j, 0]
            d1 = y[i, 1] - y[j, 1]
            distance = 0.0 + d0 * d0
            distance = distance + d1 * d1
            qp = (1.0 / (distance + 1.0)) * p[k]
            g0 = _fma(qp, d0, g0)
            g1 = _fma(qp, d1, g1)
        gradient[i, 0] = g0
        gradient[i, 1] = g1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _gradient(y, indptr, indices, p, theta, tree, stack, gradient, points, reorder):
    """openTSNE's ``kl_divergence_bh`` gradient; False when the tree arrays are too small.
    `points`: the order of the repulsions' traversals, made the Z order first if `reorder`."""
    ctr, com, length, count, leaf, child, order, size, nodes, skip = tree
    if _build_tree(y, ctr, com, length, count, leaf, child) < 0:
        return False
    m = _thread(com, length, count, leaf, child, stack, order, size, nodes, skip)
    if reorder:
        points[:] = _morton_order(y, ctr[0], length[0])
    sums = np.empty(y.shape[0])
    _repulsions(y, points, nodes, skip, m, theta, gradient, sums)
    _normalized_attraction(y, indptr, indices, p, gradient, sums)
    return True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _repulsions(y, order, nodes, skip, m, theta, gradient, sums):
    """Every point's repulsion (`_lanes`), `LANES` consecutive points of `order` at a time (the
    work arrays are reused; a group uses as many of their entries as it has points)."""
    work = (np.empty(LANES), np.empty(LANES), np.empty(LANES), np.empty(LANES),
            np.empty(LANES))
    resume, pending = np.empty(LANES, np.int32), np.empty(LANES, np.bool_)
    for start in range(0, len(order), LANES):
        _lanes(y, order[start:start + LANES], nodes, skip, m, theta, gradient, sums, work,
               resume, pending)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _normalized_attraction(y, indptr, indices, p, gradient, sums):
    """The repulsion normalized by the sum of q (summed in openTSNE's order, point 0 first),
    then the attraction added."""
    sum_q = 0.0
    for i in range(y.shape[0]):
        sum_q += sums[i]
    inverse = 1.0 / (sum_q + EPSILON)
    for i in range(y.shape[0]):
        gradient[i, 0] = gradient[i, 0] * inverse
        gradient[i, 1] = gradient[i, 1] * inverse
    _attraction(y, indptr, indices, p, gradient)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _step(y, gradient, gains, update, learning_rate, momentum, min_gain, max_step_norm):
    """openTSNE's update after the gradient, as its NumPy lines compute it (nothing fused):
    gains, momentum step, step-norm clipping, and zero-mean recentring."""
    n = y.shape[0]
    for i in range(n):
        for d in range(2):
            if np.sign(update[i, d]) != np.sign(gradient[i, d]):
                gains[i, d] = gains[i, d] + 0.2
            else:
                gains[i, d] = gains[i, d] * 0.8 + min_gain
            update[i, d] = momentum * update[i, d] - (learning_rate * gains[i, d]) * gradient[i, d]
        norm = np.sqrt(update[i, 0] * update[i, 0] + update[i, 1] * update[i, 1])
        if norm > max_step_norm:
            for d in range(2):
                update[i, d] = (update[i, d] / norm) * max_step_norm
        for d in range(2):
            y[i, d] = y[i, d] + update[i, d]
    for d in range(2):  # a self-embedding (the only kind compiled) is recentred every step
        total = 0.0
        for i in range(n):
            total += y[i, d]
        mean = total / n
        for i in range(n):
            y[i, d] = y[i, d] - mean


REORDER = 10
"""Iterations between Z orders of the points: they move little in that time, and the order of
whole traversals changes no value (it only keeps `_lanes`' neighbours close)."""


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _descend(y, indptr, indices, p, gains, update, start, n_iter, learning_rate, momentum,
             min_gain, max_step_norm, theta, tree, stack):
    """Iterations ``start .. n_iter - 1`` in place; returns the iteration whose tree did not fit
    (nothing of it done yet), or `n_iter` when all ran."""
    gradient = np.zeros_like(y)
    points = np.empty(y.shape[0], np.int64)
    for iteration in range(start, n_iter):
        reorder = (iteration - start) % REORDER == 0
        if not _gradient(y, indptr, indices, p, theta, tree, stack, gradient, points, reorder):
            return iteration
        _step(y, gradient, gains, update, learning_rate, momentum, min_gain, max_step_norm)
    return n_iter


def _capacity(n: int) -> int:
    """Nodes first allocated for a tree of `n` points (it grows x2 when a tree needs more). A
    BH tree of 300 t-SNE points has ~900 nodes (four per split)."""
    return 16 * n + 64


def _tree_arrays(capacity: int) -> tuple:
    """Empty quad tree arrays for `capacity` nodes (centres, centres of mass, side lengths,
    point counts, leaf flags, first-child indices) and for its `_thread` layout (traversal
    order, subtree sizes, rows, rows after each subtree)."""
    return (np.zeros((capacity, 2)), np.zeros((capacity, 2)), np.zeros(capacity),
            np.zeros(capacity, np.int64), np.zeros(capacity, np.bool_),
            np.zeros(capacity, np.int64), np.zeros(capacity, np.int64),
            np.zeros(capacity, np.int64), np.zeros((capacity, 4)), np.zeros(capacity, np.int64))


def _covered(embedding, P, objective_function, dof, reference_embedding, use_callbacks,
             max_grad_norm, verbose, theta=0.5) -> bool:
    """Whether `BarnesHutDescent` computes this call itself (else openTSNE's loop does)."""
    return (objective_function is kl_divergence_bh and dof == 1 and reference_embedding is None
            and sp.issparse(P) and P.format == "csr"
            and not use_callbacks and max_grad_norm is None and not verbose
            and isinstance(embedding, np.ndarray) and embedding.dtype == np.float64
            and embedding.ndim == 2 and embedding.shape[1] == 2 and embedding.shape[0] > 0
            and embedding.flags.c_contiguous and float(theta) >= 0)


_OPENTSNE_CALL = inspect.signature(gradient_descent.__call__)
"""openTSNE's ``gradient_descent.__call__`` signature: its parameters and their defaults."""


class BarnesHutDescent(gradient_descent):
    """openTSNE's ``gradient_descent`` whose Barnes-Hut loop on a 2-D self-embedding runs as one
    compiled call (same results bit for bit); every other case is openTSNE's own."""

    def __call__(self, embedding, P, n_iter, objective_function, **params):
        bound = _OPENTSNE_CALL.bind(self, embedding, P, n_iter, objective_function, **params)
        bound.apply_defaults()  # openTSNE's own defaults, so both loops see the same values
        a = bound.arguments
        if not _covered(embedding, P, objective_function, a["dof"], a["reference_embedding"],
                        a["use_callbacks"], a["max_grad_norm"], a["verbose"], a["theta"]):
            return super().__call__(embedding, P, n_iter, objective_function, **params)
        if self.update is None:
            self.update = np.zeros_like(embedding).view(np.ndarray)
        if self.gains is None:
            self.gains = np.ones_like(embedding).view(np.ndarray)
        exaggeration = 1 if a["exaggeration"] is None else a["exaggeration"]
        if exaggeration != 1:
            P *= exaggeration
        max_step_norm = np.inf if a["max_step_norm"] is None else float(a["max_step_norm"])
        self._descend(embedding.view(np.ndarray), P, int(n_iter), float(a["learning_rate"]),
                      float(a["momentum"]), float(a["min_gain"]), max_step_norm,
                      float(a["theta"]))
        if exaggeration != 1:
            P /= exaggeration
        error, _ = objective_function(embedding, P, dof=a["dof"], bh_params={"theta": a["theta"]},
                                      reference_embedding=None, n_jobs=a["n_jobs"],
                                      should_eval_error=True)
        return error, embedding

    def _descend(self, y, P, n_iter, learning_rate, momentum, min_gain, max_step_norm, theta):
        """`_descend` with tree arrays that grow (x2) until every iteration's tree fits."""
        capacity, done = _capacity(len(y)), 0
        while done < n_iter:
            if capacity > MAX_ROWS:
                raise ValueError(f"a quad tree of more than {MAX_ROWS} nodes for {len(y)} "
                                 "points: too large for the compiled descent; set "
                                 "COVERAGE_DRL_NO_REWRITES=1 to run openTSNE's own")
            tree, stack = _tree_arrays(capacity), np.zeros(capacity, np.int64)
            done = _descend(y, P.indptr, P.indices, P.data, self.gains, self.update, done,
                            n_iter, learning_rate, momentum, min_gain, max_step_norm, theta,
                            tree, stack)
            capacity *= 2


class TSNE(openTSNE.TSNE):
    """``openTSNE.TSNE`` whose embeddings optimize with `BarnesHutDescent` (same results)."""

    def prepare_initial(self, X=None, affinities=None, initialization=None):
        embedding = super().prepare_initial(X, affinities, initialization)
        embedding.optimizer = BarnesHutDescent()
        return embedding


def tsne_class() -> type:
    """The seam: our `TSNE` where the installed openTSNE (and architecture) is the proven one
    (`replication.fast.proven`), openTSNE's own ``TSNE`` otherwise; either gives the same maps."""
    from replication.fast.proven import enabled

    return TSNE if enabled("tsne_descent") else openTSNE.TSNE
