"""Batched float32 matrix products, and a square root, with one defined rounding: the same bytes on
every x86-64 CPU and for any number of rows.

Every entry is ``out[n, r, j] = ((a[n, r, 0] * b[n, 0, j] + a[n, r, 1] * b[n, 1, j]) + ...)``,
summed in column order from 0, each multiply and add rounded to float32 (numba without fast-math
contracts nothing into fused multiply-adds), then ``+ bias[n, 0, j]`` where a bias is given. That
is the arithmetic of the definition, so a row's result depends on nothing but that row: not on how
many rows go in at once, where it falls among them, or which CPU runs it.

Why not BLAS: MKL picks its kernel by shape and by CPU vendor (``MKL_CBWR=AVX2`` and
``COMPATIBLE`` each trained otherwise on an AMD EPYC than on an Intel Xeon, `data/README.md`),
and OpenBLAS's matrix-vector and edge kernels round a row otherwise than its full tiles.
`tests/test_matmul.py` checks the definition and the row invariance bitwise.

The square root is numpy's, correctly rounded as IEEE 754 requires: torch's ``sqrt`` calls MKL's
vector math, whose result depends on ``MKL_CBWR`` (on an Intel Xeon under ``COMPATIBLE``, 19 % of
a million float32 inputs differ from the correctly rounded root) and so on the CPU.
"""

from __future__ import annotations

import numba
import numpy as np
import torch

__all__ = ["bmm", "baddbmm", "sqrt"]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _row(a: np.ndarray, b: np.ndarray, out: np.ndarray, n: int, r: int) -> None:
    """``out[n, r] = a[n, r] @ b[n]`` in column order, four columns per pass over the entries
    (each entry's four additions in order, so the sum is the same)."""
    o, columns = out[n, r], a.shape[2]
    o[:] = 0
    c = 0
    while c + 4 <= columns:
        x0, x1, x2, x3 = a[n, r, c], a[n, r, c + 1], a[n, r, c + 2], a[n, r, c + 3]
        w0, w1, w2, w3 = b[n, c], b[n, c + 1], b[n, c + 2], b[n, c + 3]
        for j in range(o.shape[0]):
            o[j] = (((o[j] + x0 * w0[j]) + x1 * w1[j]) + x2 * w2[j]) + x3 * w3[j]
        c += 4
    while c < columns:
        x, w = a[n, r, c], b[n, c]
        for j in range(o.shape[0]):
            o[j] = o[j] + x * w[j]
        c += 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rows4(a: np.ndarray, b: np.ndarray, out: np.ndarray, n: int, r: int) -> None:
    """`_row` for rows ``r .. r + 3`` at once: each pass loads four rows of `b` once for four rows
    of `out` (sixteen products per entry load and store, which keeps the core computing rather
    than moving entries), every entry still its own sum in column order."""
    o0, o1, o2, o3 = out[n, r], out[n, r + 1], out[n, r + 2], out[n, r + 3]
    o0[:] = 0
    o1[:] = 0
    o2[:] = 0
    o3[:] = 0
    columns, c = a.shape[2], 0
    while c + 4 <= columns:
        w0, w1, w2, w3 = b[n, c], b[n, c + 1], b[n, c + 2], b[n, c + 3]
        p, q, s, t = a[n, r], a[n, r + 1], a[n, r + 2], a[n, r + 3]
        p0, p1, p2, p3 = p[c], p[c + 1], p[c + 2], p[c + 3]
        q0, q1, q2, q3 = q[c], q[c + 1], q[c + 2], q[c + 3]
        s0, s1, s2, s3 = s[c], s[c + 1], s[c + 2], s[c + 3]
        t0, t1, t2, t3 = t[c], t[c + 1], t[c + 2], t[c + 3]
        for j in range(o0.shape[0]):
            o0[j] = (((o0[j] + p0 * w0[j]) + p1 * w1[j]) + p2 * w2[j]) + p3 * w3[j]
            o1[j] = (((o1[j] + q0 * w0[j]) + q1 * w1[j]) + q2 * w2[j]) + q3 * w3[j]
            o2[j] = (((o2[j] + s0 * w0[j]) + s1 * w1[j]) + s2 * w2[j]) + s3 * w3[j]
            o3[j] = (((o3[j] + t0 * w0[j]) + t1 * w1[j]) + t2 * w2[j]) + t3 * w3[j]
        c += 4
    while c < columns:
        x0, x1, x2, x3 = a[n, r, c], a[n, r + 1, c], a[n, r + 2, c], a[n, r + 3, c]
        w = b[n, c]
        for j in range(w.shape[0]):
            o0[j] = o0[j] + x0 * w[j]
            o1[j] = o1[j] + x1 * w[j]
            o2[j] = o2[j] + x2 * w[j]
            o3[j] = o3[j] + x3 * w[j]
        c += 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _bmm(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out[n] = a[n] @ b[n]`` for (N, R, C) @ (N, C, M), `b` with contiguous rows and `a` of
    any strides (a transposed view is read in place): four rows at a time, the last ``R % 4``
    one by one."""
    rows = a.shape[1]
    for n in range(a.shape[0]):
        r = 0
        while r + 4 <= rows:
            _rows4(a, b, out, n, r)
            r += 4
        while r < rows:
            _row(a, b, out, n, r)
            r += 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _bmm_narrow(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """`_bmm` for products a few columns wide (a Q-value head), where its loop over columns is
    too short to fill a vector: each entry the same sum in column order, the rows side by side
    (`a[n]` is copied transposed to a scratch block first, so `a` may have any strides)."""
    rows, columns, width = a.shape[1], a.shape[2], b.shape[2]
    at = np.empty((columns, rows), np.float32)
    o = np.empty((width, rows), np.float32)
    for n in range(a.shape[0]):
        for r in range(rows):
            for c in range(columns):
                at[c, r] = a[n, r, c]
        o[:] = 0
        c = 0
        while c + 4 <= columns:  # four columns per pass, each entry's additions in order
            x0, x1, x2, x3 = at[c], at[c + 1], at[c + 2], at[c + 3]
            for j in range(width):
                oj, w0, w1 = o[j], b[n, c, j], b[n, c + 1, j]
                w2, w3 = b[n, c + 2, j], b[n, c + 3, j]
                for r in range(rows):
                    oj[r] = (((oj[r] + x0[r] * w0) + x1[r] * w1) + x2[r] * w2) + x3[r] * w3
            c += 4
        while c < columns:
            x = at[c]
            for j in range(width):
                w, oj = b[n, c, j], o[j]
                for r in range(rows):
                    oj[r] = oj[r] + x[r] * w
            c += 1
        for r in range(rows):
            for j in range(width):
                out[n, r, j] = o[j, r]


NARROW = 4
"""Products at most this many columns wide (and at least `NARROW_ROWS` rows) go to `_bmm_narrow`."""
NARROW_ROWS = 16


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _add_bias(out: np.ndarray, bias: np.ndarray) -> None:
    for n in range(out.shape[0]):
        for r in range(out.shape[1]):
            for j in range(out.shape[2]):
                out[n, r, j] = out[n, r, j] + bias[n, 0, j]


def _checked(name: str, t: torch.Tensor, ndim: int = 3, contiguous: bool = True) -> np.ndarray:
    """`t` as a numpy view (a copy only where `contiguous` asks for rows and `t` has none)."""
    if t.dtype != torch.float32 or t.dim() != ndim:
        raise ValueError(f"{name} must be a float32 tensor of {ndim} dimensions, got "
                         f"{t.dtype} of shape {tuple(t.shape)}")
    if t.requires_grad:
        t = t.detach()
    return (t.contiguous() if contiguous and not t.is_contiguous() else t).numpy()


def bmm(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``a[n] @ b[n]`` for float32 (N, R, C) and (N, C, M) tensors, as the module defines it (`a`
    of any strides is read in place; a transposed `b` is copied to rows first)."""
    w = _checked("b", b)
    if a.dim() != 3 or a.shape[0] != w.shape[0] or a.shape[2] != w.shape[1]:
        _checked("a", a)
        raise ValueError(f"bmm: shapes {tuple(a.shape)} and {tuple(b.shape)} do not multiply")
    n, rows, width = a.shape[0], a.shape[1], w.shape[2]
    out = np.empty((n, rows, width), np.float32)
    kernel = _bmm_narrow if width <= NARROW and rows >= NARROW_ROWS else _bmm
    kernel(_checked("a", a, contiguous=False), w, out)  # both read `a` of any strides in place
    return torch.from_numpy(out)


def baddbmm(bias: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``a[n] @ b[n] + bias[n]`` with `bias` (N, 1, M): the product first, then the bias."""
    out = bmm(a, b)
    _add_bias(out.numpy(), _checked("bias", bias))
    return out


def sqrt(t: torch.Tensor) -> torch.Tensor:
    """The correctly rounded square root of a float32 tensor (a new tensor)."""
    return torch.from_numpy(np.sqrt(_checked("t", t, t.dim())))
