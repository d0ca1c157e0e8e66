"""torch 2.13.0's float32 ``sum`` on the CPU, replicated in numba: the same additions in the same
order, so the stacked DQN's bias gradients and gradient norms keep torch's bits without a torch
call (`replication.fast.kernels.dqn_step`).

torch sums floats by a cascade (``aten/src/ATen/native/cpu/SumKernel.cpp``, ``multi_row_sum``):
running sums of chunks of at least 16 terms, summed in chunks in turn, four levels deep; along a
contiguous axis it keeps four interleaved partial sums (``row_sum``, "ilp") of 8-float vectors
(``ATEN_CPU_CAPABILITY=avx2``, which `replication.experiment.codepaths` pins). Which of those
layouts a sum takes depends on the tensor's shape; `column_sums` and `row_square_sums` follow
the kernel's choice for the two shapes the update reduces. `tests/test_reductions.py` compares
them bit for bit with ``torch.sum`` over many shapes and values.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["column_sums", "row_square_sums"]

_F0 = np.float32(0)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _cascade(x: np.ndarray, out: np.ndarray, acc: np.ndarray) -> None:
    """``multi_row_sum`` over the lanes (columns) of `x` (size, lanes) at once: ``out[l]`` is
    the cascade sum of column l (the lanes side by side, so the loops vectorize); `acc` (4, at
    least lanes) is scratch for the four levels."""
    size, lanes = x.shape
    bits = 0
    while (1 << bits) < size:
        bits += 1
    power = max(4, bits // 4)
    step, mask = 1 << power, (1 << power) - 1
    a0, a1, a2, a3 = acc[0, :lanes], acc[1, :lanes], acc[2, :lanes], acc[3, :lanes]
    a0[:], a1[:], a2[:], a3[:] = 0, 0, 0, 0
    i = 0
    while i + step <= size:
        for _ in range(step):
            for lane in range(lanes):
                a0[lane] = a0[lane] + x[i, lane]
            i += 1
        for lane in range(lanes):
            a1[lane], a0[lane] = a1[lane] + a0[lane], _F0
        if i & (mask << power):
            continue
        for lane in range(lanes):
            a2[lane], a1[lane] = a2[lane] + a1[lane], _F0
        if i & (mask << 2 * power):
            continue
        for lane in range(lanes):
            a3[lane], a2[lane] = a3[lane] + a2[lane], _F0
    while i < size:
        for lane in range(lanes):
            a0[lane] = a0[lane] + x[i, lane]
        i += 1
    for lane in range(lanes):
        out[lane] = ((a0[lane] + a1[lane]) + a2[lane]) + a3[lane]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _interleaved(x: np.ndarray, out: np.ndarray, acc: np.ndarray, parts: np.ndarray) -> None:
    """``row_sum`` over the lanes of `x` (size, lanes): four cascades over every fourth row,
    the last ``size % 4`` rows added to the first, then the four summed in order (`acc` and
    `parts`, (4, at least lanes), scratch)."""
    size, lanes = x.shape
    n = size // 4
    for p in range(4):
        _cascade(x[p:4 * n:4], parts[p, :lanes], acc)
    for i in range(4 * n, size):
        for lane in range(lanes):
            parts[0, lane] = parts[0, lane] + x[i, lane]
    for lane in range(lanes):
        out[lane] = ((parts[0, lane] + parts[1, lane]) + parts[2, lane]) + parts[3, lane]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _contiguous(x: np.ndarray) -> np.float32:
    """``x.sum()`` of a contiguous row: ``vectorized_inner_sum`` (8-float vectors, four
    interleaved, i.e. 32 lanes of `_cascade`; the vectors past them onto the first four, the
    terms past the last vector first, then the lanes in order), or for fewer than 8 terms
    ``scalar_inner_sum``; stored onto the zeroed output (``0 + s``)."""
    size = x.shape[0]
    acc = np.empty((4, 32), np.float32)
    if size < 8:
        one = np.empty(1, np.float32)
        _interleaved(x.reshape((size, 1)), one, acc, np.empty((4, 1), np.float32))
        return _F0 + one[0]
    vectors = size // 8
    n, total = vectors // 4, _F0
    parts = np.empty(32, np.float32)
    _cascade(x[:32 * n].reshape((n, 32)), parts, acc)
    for v in range(4 * n, vectors):
        for lane in range(8):
            parts[lane] = parts[lane] + x[8 * v + lane]
    for k in range(8 * vectors, size):
        total = total + x[k]
    for lane in range(8):
        total = total + (((parts[lane] + parts[8 + lane]) + parts[16 + lane]) + parts[24 + lane])
    return _F0 + total


@numba.njit(cache=True, nogil=True, error_model="numpy")
def column_sums(g: np.ndarray, out: np.ndarray) -> None:
    """``out[n] = g[n].sum(0)`` for C-contiguous float32 `g` (N, B, F): torch's
    ``g.sum(1)``. Along B at stride F: ``vectorized_outer_sum`` for F >= 8 (columns in blocks
    of 32 by `_cascade`, the rest `_interleaved`), ``scalar_outer_sum`` below (blocks of 4); a
    single column is a contiguous sum."""
    rows, size, width = g.shape
    direct = (width // 32) * 32 if width >= 8 else (width // 4) * 4
    sums = np.empty(width, np.float32)
    acc, parts = np.empty((4, width), np.float32), np.empty((4, width), np.float32)
    for n in range(rows):
        if width == 1:
            out[n, 0] = _contiguous(g[n].ravel())
            continue
        if direct == width:  # a C-contiguous block, whose loops vectorize without checks
            _cascade(g[n], sums, acc)
        elif direct:
            _cascade(g[n, :, :direct], sums[:direct], acc)
        if direct < width:
            _interleaved(g[n, :, direct:], sums[direct:], acc, parts)
        for f in range(width):
            out[n, f] = _F0 + sums[f]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def row_square_sums(g: np.ndarray, out: np.ndarray) -> None:
    """``out[r] = (g[r] * g[r]).sum()`` for C-contiguous float32 `g` (R, P): torch's
    ``g.pow(2).sum(1)`` (``pow`` by 2 is ``x * x``)."""
    squares = np.empty(g.shape[1], np.float32)
    for r in range(g.shape[0]):
        for k in range(g.shape[1]):
            squares[k] = g[r, k] * g[r, k]
        out[r] = _contiguous(squares)
