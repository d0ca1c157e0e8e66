"""Batched float32 matrix products, and a square root, with one defined rounding: the same bytes on
every x86-64 CPU and for any number of rows.

Every entry is ``out[n, r, j] = ((a[n, r, 0] * b[n, 0, j] + a[n, r, 1] * b[n, 1, j]) + ...)``,
summed in column order from 0, each multiply and add rounded to float32 (numba without fast-math
contracts nothing into fused multiply-adds), then ``+ bias[n, 0, j]`` where a bias is given. That
is the arithmetic of the definition, so a row's result depends on nothing but that row: not on how
many rows go in at once, where it falls among them, or which CPU runs it. The kernels keep tiles
of four rows by sixteen entries in 8-wide vector registers through the sum (`_tile`), which moves
where a partial sum lives, never the order of its additions.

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
from llvmlite import ir
from numba import types
from numba.extending import intrinsic, models, overload, register_model

__all__ = ["bmm", "baddbmm", "flat_layout", "mlp_rows", "product", "sqrt", "transpose"]


# ----------------------------------------------------------------------------- 8-wide vectors
# Eight float32 lanes as one LLVM vector, so a tile of `out` stays in registers while its sums run
# over the columns (LLVM's own vectorizer keeps them in memory). Each lane's multiply and add are
# IEEE float32 operations with no fast-math flags, never contracted into a fused multiply-add: a
# lane computes what the scalar code would.

_F8 = ir.VectorType(ir.FloatType(), 8)


class _Vec8(types.Type):
    def __init__(self) -> None:
        super().__init__(name="Vec8f32")


_vec8 = _Vec8()


@register_model(_Vec8)
class _Vec8Model(models.PrimitiveModel):
    def __init__(self, dmm, fe_type) -> None:
        super().__init__(dmm, fe_type, _F8)


def _row_vector(a) -> bool:
    return isinstance(a, types.Array) and a.ndim == 1 and a.layout == "C" and a.dtype == types.float32


def _address(context, builder, array_type, array, index):
    data = context.make_array(array_type)(context, builder, array).data
    return builder.bitcast(builder.gep(data, [index]), ir.PointerType(_F8))


@intrinsic
def _load8(typingctx, a, i):
    """``a[i:i + 8]`` of a contiguous float32 row (the caller keeps ``i + 8 <= len(a)``)."""
    if not _row_vector(a):
        return None
    return _vec8(a, i), lambda context, builder, sig, args: builder.load(
        _address(context, builder, sig.args[0], args[0], args[1]), align=4)


@intrinsic
def _store8(typingctx, a, i, v):
    """``a[i:i + 8] = v``."""
    if not _row_vector(a):
        return None

    def codegen(context, builder, sig, args):
        builder.store(args[2], _address(context, builder, sig.args[0], args[0], args[1]), align=4)
        return context.get_dummy_value()
    return types.none(a, i, v), codegen


@intrinsic
def _splat8(typingctx, x):
    """`x` (float32) in all eight lanes."""
    def codegen(context, builder, sig, args):
        lane0 = builder.insert_element(ir.Constant(_F8, ir.Undefined), args[0],
                                       ir.Constant(ir.IntType(32), 0))
        return builder.shuffle_vector(lane0, ir.Constant(_F8, ir.Undefined),
                                      ir.Constant(ir.VectorType(ir.IntType(32), 8), [0] * 8))
    return _vec8(types.float32), codegen


@intrinsic
def _muladd8(typingctx, acc, x, w):
    """``acc + x * w`` lane by lane: the product rounded, then the sum rounded."""
    return _vec8(_vec8, _vec8, _vec8), lambda context, builder, sig, args: builder.fadd(
        args[0], builder.fmul(args[1], args[2]))


@intrinsic
def _zero8(typingctx):
    return _vec8(), lambda context, builder, sig, args: ir.Constant(_F8, [0.0] * 8)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _tile(a: np.ndarray, b: np.ndarray, out: np.ndarray, r: int, j: int) -> None:
    """``out[r:r + 4, j:j + 16] = a[r:r + 4] @ b[:, j:j + 16]``, every entry its sum in column
    order, the sixteen entries of each of the four rows in two vectors held through the sum."""
    c00, c01, c10, c11 = _zero8(), _zero8(), _zero8(), _zero8()
    c20, c21, c30, c31 = _zero8(), _zero8(), _zero8(), _zero8()
    p, q, s, t = a[r], a[r + 1], a[r + 2], a[r + 3]
    for c in range(a.shape[1]):
        w = b[c]
        w0, w1 = _load8(w, j), _load8(w, j + 8)
        x = _splat8(p[c])
        c00, c01 = _muladd8(c00, x, w0), _muladd8(c01, x, w1)
        x = _splat8(q[c])
        c10, c11 = _muladd8(c10, x, w0), _muladd8(c11, x, w1)
        x = _splat8(s[c])
        c20, c21 = _muladd8(c20, x, w0), _muladd8(c21, x, w1)
        x = _splat8(t[c])
        c30, c31 = _muladd8(c30, x, w0), _muladd8(c31, x, w1)
    for o, lo, hi in ((out[r], c00, c01), (out[r + 1], c10, c11), (out[r + 2], c20, c21),
                      (out[r + 3], c30, c31)):
        _store8(o, j, lo)
        _store8(o, j + 8, hi)


def _shuffle8(mask: list[int]):
    """An intrinsic picking eight lanes of two vectors (0-7: the first's, 8-15: the second's)."""
    @intrinsic
    def shuffle(typingctx, a, b):
        lanes = ir.Constant(ir.VectorType(ir.IntType(32), 8), mask)
        return _vec8(_vec8, _vec8), lambda context, builder, sig, args: builder.shuffle_vector(
            args[0], args[1], lanes)
    return shuffle


# the three steps of an 8 x 8 transpose (AVX's unpack, shuffle and 128-bit permute patterns)
_unpack_lo = _shuffle8([0, 8, 1, 9, 4, 12, 5, 13])
_unpack_hi = _shuffle8([2, 10, 3, 11, 6, 14, 7, 15])
_pairs_lo = _shuffle8([0, 1, 8, 9, 4, 5, 12, 13])
_pairs_hi = _shuffle8([2, 3, 10, 11, 6, 7, 14, 15])
_halves_lo = _shuffle8([0, 1, 2, 3, 8, 9, 10, 11])
_halves_hi = _shuffle8([4, 5, 6, 7, 12, 13, 14, 15])


@numba.njit(cache=True, nogil=True)
def _block8(a: np.ndarray, r: int, c: int, out: np.ndarray) -> None:
    """``out[c:c + 8, r:r + 8] = a[r:r + 8, c:c + 8].T`` in registers (a copy: no arithmetic)."""
    t0 = _unpack_lo(_load8(a[r], c), _load8(a[r + 1], c))
    t1 = _unpack_hi(_load8(a[r], c), _load8(a[r + 1], c))
    t2 = _unpack_lo(_load8(a[r + 2], c), _load8(a[r + 3], c))
    t3 = _unpack_hi(_load8(a[r + 2], c), _load8(a[r + 3], c))
    t4 = _unpack_lo(_load8(a[r + 4], c), _load8(a[r + 5], c))
    t5 = _unpack_hi(_load8(a[r + 4], c), _load8(a[r + 5], c))
    t6 = _unpack_lo(_load8(a[r + 6], c), _load8(a[r + 7], c))
    t7 = _unpack_hi(_load8(a[r + 6], c), _load8(a[r + 7], c))
    u0, u1, u2, u3 = _pairs_lo(t0, t2), _pairs_hi(t0, t2), _pairs_lo(t1, t3), _pairs_hi(t1, t3)
    u4, u5, u6, u7 = _pairs_lo(t4, t6), _pairs_hi(t4, t6), _pairs_lo(t5, t7), _pairs_hi(t5, t7)
    _store8(out[c], r, _halves_lo(u0, u4))
    _store8(out[c + 1], r, _halves_lo(u1, u5))
    _store8(out[c + 2], r, _halves_lo(u2, u6))
    _store8(out[c + 3], r, _halves_lo(u3, u7))
    _store8(out[c + 4], r, _halves_hi(u0, u4))
    _store8(out[c + 5], r, _halves_hi(u1, u5))
    _store8(out[c + 6], r, _halves_hi(u2, u6))
    _store8(out[c + 7], r, _halves_hi(u3, u7))


@numba.njit(cache=True, nogil=True)
def transpose(a: np.ndarray, out: np.ndarray) -> None:
    """``out[:] = a.T`` for contiguous float32 `a` (R, C) and `out` (C, R): 8 x 8 blocks through
    vector shuffles, the edges entry by entry (for the kernels whose sums need a's columns as
    rows; a scalar transpose cost the DQN's narrow products more than their arithmetic)."""
    rows, columns = a.shape
    if out.shape[0] != columns or out.shape[1] != rows:  # the blocks write through raw pointers
        raise ValueError("transpose: out must have a's shape reversed")
    r8, c8 = rows - rows % 8, columns - columns % 8
    for r in range(0, r8, 8):
        for c in range(0, c8, 8):
            _block8(a, r, c, out)
    for r in range(rows):
        for c in range(c8 if r < r8 else 0, columns):
            out[c, r] = a[r, c]


def _columns(a: np.ndarray) -> np.ndarray:
    """(C, R) rows holding the columns of `a` (R, C), inside numba kernels only: ``a.T`` itself
    where that is C-contiguous (`a` a transposed row-major array), else a copy (`transpose`
    where `a` has rows, entry by entry at other strides)."""
    raise NotImplementedError("_columns is called from numba kernels only")


@overload(_columns)
def _columns_by_layout(a):
    if a.layout == "F":
        return lambda a: a.T
    if a.layout == "C":
        def by_blocks(a):
            at = np.empty((a.shape[1], a.shape[0]), np.float32)
            transpose(a, at)
            return at
        return by_blocks

    def by_entries(a):
        at = np.empty((a.shape[1], a.shape[0]), np.float32)
        for r in range(a.shape[0]):
            for c in range(a.shape[1]):
                at[c, r] = a[r, c]
        return at
    return by_entries


# ----------------------------------------------------------------------------- the products


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _row(a: np.ndarray, b: np.ndarray, o: np.ndarray) -> None:
    """``o = a @ b`` for one row `a` (C,) and `b` (C, M), in column order, four columns per pass
    over the entries (each entry's four additions in order, so the sum is the same)."""
    o[:] = 0
    columns, c = a.shape[0], 0
    while c + 4 <= columns:
        x0, x1, x2, x3 = a[c], a[c + 1], a[c + 2], a[c + 3]
        w0, w1, w2, w3 = b[c], b[c + 1], b[c + 2], b[c + 3]
        for j in range(o.shape[0]):
            o[j] = (((o[j] + x0 * w0[j]) + x1 * w1[j]) + x2 * w2[j]) + x3 * w3[j]
        c += 4
    while c < columns:
        x, w = a[c], b[c]
        for j in range(o.shape[0]):
            o[j] = o[j] + x * w[j]
        c += 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rows4(a: np.ndarray, b: np.ndarray, out: np.ndarray, r: int, j0: int) -> None:
    """`_row` for rows ``r .. r + 3`` of `a` (R, C) at once, in the columns of `out` from `j0`
    (those `_tile` leaves): each pass loads four rows of `b` once for four rows of `out`, every
    entry still its own sum in column order."""
    o0, o1, o2, o3 = out[r], out[r + 1], out[r + 2], out[r + 3]
    p, q, s, t = a[r], a[r + 1], a[r + 2], a[r + 3]
    o0[j0:] = 0
    o1[j0:] = 0
    o2[j0:] = 0
    o3[j0:] = 0
    columns, width, c = a.shape[1], out.shape[1], 0
    while c + 4 <= columns:
        w0, w1, w2, w3 = b[c], b[c + 1], b[c + 2], b[c + 3]
        p0, p1, p2, p3 = p[c], p[c + 1], p[c + 2], p[c + 3]
        q0, q1, q2, q3 = q[c], q[c + 1], q[c + 2], q[c + 3]
        s0, s1, s2, s3 = s[c], s[c + 1], s[c + 2], s[c + 3]
        t0, t1, t2, t3 = t[c], t[c + 1], t[c + 2], t[c + 3]
        for j in range(j0, width):
            o0[j] = (((o0[j] + p0 * w0[j]) + p1 * w1[j]) + p2 * w2[j]) + p3 * w3[j]
            o1[j] = (((o1[j] + q0 * w0[j]) + q1 * w1[j]) + q2 * w2[j]) + q3 * w3[j]
            o2[j] = (((o2[j] + s0 * w0[j]) + s1 * w1[j]) + s2 * w2[j]) + s3 * w3[j]
            o3[j] = (((o3[j] + t0 * w0[j]) + t1 * w1[j]) + t2 * w2[j]) + t3 * w3[j]
        c += 4
    while c < columns:
        w, x0, x1, x2, x3 = b[c], p[c], q[c], s[c], t[c]
        for j in range(j0, width):
            o0[j] = o0[j] + x0 * w[j]
            o1[j] = o1[j] + x1 * w[j]
            o2[j] = o2[j] + x2 * w[j]
            o3[j] = o3[j] + x3 * w[j]
        c += 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _product(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = a @ b`` for `a` (R, C) of any strides, `b` (C, M) and `out` contiguous: tiles of
    four rows by sixteen columns in vectors (`_tile`), the columns past the last tile and the
    last ``R % 4`` rows by the loops above."""
    rows, width, r = a.shape[0], out.shape[1], 0
    tiled = width - width % 16
    while r + 4 <= rows:
        for j in range(0, tiled, 16):
            _tile(a, b, out, r, j)
        if tiled < width:
            _rows4(a, b, out, r, tiled)
        r += 4
    while r < rows:
        _row(a[r], b, out[r])
        r += 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _narrow(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """`_product` for products a few columns wide (a Q-value head), where a row's entries are
    too few to fill a vector: each entry the same sum in column order, the rows side by side
    (over `a`'s columns as rows, `_columns`, so `a` may have any strides, as `b`)."""
    rows, columns, width = a.shape[0], a.shape[1], b.shape[1]
    at = _columns(a)
    o = np.zeros((width, rows), np.float32)
    c = 0
    while c + 4 <= columns:  # four columns per pass, each entry's additions in order
        x0, x1, x2, x3 = at[c], at[c + 1], at[c + 2], at[c + 3]
        for j in range(width):
            oj, w0, w1, w2, w3 = o[j], b[c, j], b[c + 1, j], b[c + 2, j], b[c + 3, j]
            for r in range(rows):
                oj[r] = (((oj[r] + x0[r] * w0) + x1[r] * w1) + x2[r] * w2) + x3[r] * w3
        c += 4
    while c < columns:
        x = at[c]
        for j in range(width):
            w, oj = b[c, j], o[j]
            for r in range(rows):
                oj[r] = oj[r] + x[r] * w
        c += 1
    for r in range(rows):
        for j in range(width):
            out[r, j] = o[j, r]


NARROW = 4
"""Products at most this many columns wide (and at least `NARROW_ROWS` rows) go to `_narrow`."""
NARROW_ROWS = 16


@numba.njit(cache=True, nogil=True, error_model="numpy")
def product(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = a @ b`` as the module defines it, for float32 `a` (R, C) of any strides, `b` (C, M)
    and `out` (R, M) contiguous: the kernel of one seed's product, for other numba kernels
    (`replication.fast.kernels`) to call."""
    if out.shape[1] <= NARROW and a.shape[0] >= NARROW_ROWS:
        _narrow(a, b, out)
    else:
        _product(a, b, out)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _bmm(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out[n] = a[n] @ b[n]`` for (N, R, C) @ (N, C, M), `a` of any strides."""
    for n in range(a.shape[0]):
        product(a[n], b[n], out[n])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _add_bias(out: np.ndarray, bias: np.ndarray) -> None:
    for n in range(out.shape[0]):
        for r in range(out.shape[1]):
            for j in range(out.shape[2]):
                out[n, r, j] = out[n, r, j] + bias[n, 0, j]


def flat_layout(sizes) -> np.ndarray:
    """Where each layer of a ReLU MLP with layer widths `sizes` lives in one flat row of weights:
    (layers, 3) int64 rows ``(start column, fan_in, fan_out)``, the layer's ``W`` (fan_in,
    fan_out) row-major from ``start``, then its ``b`` (fan_out,), layer after layer. The one
    definition of `replication.dqn.StackedDQN.flat`'s layout, which `mlp_rows`,
    `replication.fast.torch` and `StackedDQN`'s views read."""
    sizes = np.asarray(sizes, np.int64)
    if sizes.ndim != 1 or len(sizes) < 2 or (sizes < 1).any():
        raise ValueError(f"layer widths must be two or more positive ints, got {sizes.tolist()}")
    fan_in, fan_out = sizes[:-1], sizes[1:]
    starts = np.concatenate([[0], np.cumsum((fan_in + 1) * fan_out)[:-1]])
    return np.stack([starts, fan_in, fan_out], axis=1)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _mlp_rows(flat: np.ndarray, layout: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """Row n of `out` is ``x[n]`` through the ReLU MLP whose weights are row n of `flat`."""
    widest = max(layout[:, 1].max(), layout[:, 2].max())
    h, o = np.empty(widest, np.float32), np.empty(widest, np.float32)
    last = layout.shape[0] - 1
    for n in range(flat.shape[0]):
        h[:layout[0, 1]] = x[n]
        for layer in range(layout.shape[0]):
            start, fan_in, fan_out = layout[layer, 0], layout[layer, 1], layout[layer, 2]
            end = start + fan_in * fan_out
            weights = flat[n, start:end].reshape((fan_in, fan_out))
            bias = flat[n, end:end + fan_out]
            _row(h[:fan_in], weights, o[:fan_out])
            for j in range(fan_out):
                v = o[j] + bias[j]
                h[j] = np.float32(0) if layer != last and v < 0 else v  # torch's relu: nan stays
        out[n] = h[:layout[last, 2]]


def mlp_rows(flat: np.ndarray, layout: np.ndarray, x: np.ndarray) -> np.ndarray:
    """One input per row through a ReLU MLP per row, in one call: `flat` (N, P) holds row n's
    layers as `layout` (`flat_layout`'s) places them (`replication.dqn.StackedDQN.flat`), `x`
    (N, in). The same bytes as `baddbmm` layer by layer with ``torch.relu_`` between
    (`tests/test_matmul.py`), without a torch call per layer: the acting step of N seeds at
    every env step (so the layout is the caller's, computed once)."""
    start, fan_in, fan_out = (int(v) for v in layout[-1])
    expected, width = start + (fan_in + 1) * fan_out, int(layout[0, 1])
    if flat.dtype != np.float32 or x.dtype != np.float32:
        raise ValueError(f"mlp_rows: flat and x must be float32, got {flat.dtype} and {x.dtype}")
    if flat.ndim != 2 or flat.shape[1] != expected or x.shape != (flat.shape[0], width):
        sizes = [width, *layout[:, 2].tolist()]
        raise ValueError(f"mlp_rows: flat {flat.shape} and x {x.shape} do not fit layer widths "
                         f"{sizes} (flat needs {expected} columns, x {width})")
    out = np.empty((flat.shape[0], fan_out), np.float32)
    _mlp_rows(np.ascontiguousarray(flat), layout, np.ascontiguousarray(x), out)
    return out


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
    of any strides is read in place, `b` copied to rows first where it has none)."""
    x, w = _checked("a", a, contiguous=False), _checked("b", b)
    if x.shape[0] != w.shape[0] or x.shape[2] != w.shape[1]:
        raise ValueError(f"bmm: shapes {tuple(a.shape)} and {tuple(b.shape)} do not multiply")
    out = np.empty((x.shape[0], x.shape[1], w.shape[2]), np.float32)
    _bmm(x, w, out)
    return torch.from_numpy(out)


def baddbmm(bias: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``a[n] @ b[n] + bias[n]`` with `bias` (N, 1, M): the product first, then the bias."""
    out = bmm(a, b)
    _add_bias(out.numpy(), _checked("bias", bias))
    return out


def sqrt(t: torch.Tensor) -> torch.Tensor:
    """The correctly rounded square root of a float32 tensor (a new tensor)."""
    return torch.from_numpy(np.sqrt(_checked("t", t, t.dim())))
