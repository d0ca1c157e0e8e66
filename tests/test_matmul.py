"""The portable products (`replication.matmul`): each entry is its definition's sum, so a row's
result is the same however many rows go in at once, and wherever it falls among them."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from replication.dqn import forward, init_params, q_values
from replication.matmul import baddbmm, bmm, flat_layout, mlp_rows, product, transpose


def _definition(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``sum_c a[..., c] * b[c, :]`` in column order, each float32 multiply and add rounded: numpy's
    elementwise float32 arithmetic, an implementation independent of the kernel's."""
    out = np.zeros((*a.shape[:-1], b.shape[-1]), np.float32)
    for c in range(a.shape[-1]):
        out = out + a[..., c:c + 1] * b[..., c:c + 1, :]
    return out


def _random(shape, seed):
    return np.random.default_rng(seed).standard_normal(shape).astype(np.float32)


@pytest.mark.parametrize("shape", [(3, 1, 4, 64), (2, 7, 64, 64), (5, 64, 64, 2), (1, 13, 3, 5),
                                   (3, 9, 8, 40)])
def test_every_entry_is_the_sum_in_column_order(shape):
    n, r, c, m = shape
    a, b = _random((n, r, c), 0), _random((n, c, m), 1)
    got = bmm(torch.from_numpy(a), torch.from_numpy(b)).numpy()
    assert np.array_equal(got, _definition(a, b))


def test_a_blas_product_is_not_the_definition_so_the_test_above_can_fail():
    a, b = _random((4, 64, 64), 2), _random((4, 64, 64), 3)
    assert not np.array_equal(np.matmul(a, b), _definition(a, b))


def test_the_bias_is_added_after_the_product():
    a, b, bias = _random((2, 5, 8), 4), _random((2, 8, 3), 5), _random((2, 1, 3), 6)
    got = baddbmm(torch.from_numpy(bias), torch.from_numpy(a), torch.from_numpy(b)).numpy()
    assert np.array_equal(got, _definition(a, b) + bias)


def test_transposed_views_multiply_as_their_values():
    a, b = _random((2, 6, 9), 7), _random((2, 4, 6), 8)
    ta, tb = torch.from_numpy(a).transpose(1, 2), torch.from_numpy(b).transpose(1, 2)
    got = bmm(ta, tb).numpy()
    assert np.array_equal(got, _definition(a.transpose(0, 2, 1).copy(), b.transpose(0, 2, 1).copy()))


@pytest.mark.parametrize("width", [1, 2, 4])
@pytest.mark.parametrize("transposed", [False, True])
def test_a_narrow_product_of_many_rows_is_the_definition_whatever_the_strides(width, transposed):
    """The Q-value head's products (`_narrow`), from a contiguous or a transposed `a`."""
    a, b = _random((3, 64, 40), 10 + width), _random((3, 40, width), 11)
    ta = (torch.from_numpy(a.transpose(0, 2, 1).copy()).transpose(1, 2) if transposed
          else torch.from_numpy(a))
    assert np.array_equal(bmm(ta, torch.from_numpy(b)).numpy(), _definition(a, b))


@pytest.mark.parametrize("layout", ["rows", "columns", "strided"])
def test_a_narrow_product_reads_a_of_each_layout_as_its_values(layout):
    """`product` compiled for `a` row-major (its columns copied by 8 x 8 blocks, with edges: 61
    rows, 37 columns), column-major (``a.T`` read in place) and strided (copied entry by entry)."""
    a, b = _random((61, 37), 20), _random((37, 2), 21)
    given_a = {"rows": a, "columns": np.asfortranarray(a),
               "strided": np.repeat(a, 2, axis=1)[:, ::2]}[layout]
    out = np.empty((61, 2), np.float32)
    product(given_a, b, out)
    assert np.array_equal(out, _definition(a, b))


@pytest.mark.parametrize("shape", [(64, 64), (8, 8), (61, 37), (3, 70), (70, 3), (0, 4)])
def test_the_block_transpose_is_the_transpose(shape):
    a = _random(shape, 22)
    out = np.full(shape[::-1], np.nan, np.float32)
    transpose(a, out)
    assert np.array_equal(out, a.T)


def test_a_transpose_into_the_wrong_shape_is_refused():
    with pytest.raises(ValueError, match="a's shape reversed"):
        transpose(np.zeros((16, 8), np.float32), np.zeros((16, 8), np.float32))


@settings(max_examples=30, deadline=None)
@given(rows=st.integers(1, 70), cuts=st.lists(st.integers(1, 69), max_size=6),
       inner=st.sampled_from([1, 4, 5, 64]), width=st.sampled_from([1, 2, 9, 40, 64]))
def test_any_rows_at_once_equal_the_same_rows_split_any_other_way(rows, cuts, inner, width):
    a, b = _random((2, rows, inner), rows), _random((2, inner, width), inner)
    whole = bmm(torch.from_numpy(a), torch.from_numpy(b)).numpy()
    edges = [0, *sorted({c for c in cuts if c < rows}), rows]
    parts = [bmm(torch.from_numpy(a[:, s:e].copy()), torch.from_numpy(b)).numpy()
             for s, e in zip(edges[:-1], edges[1:])]
    assert np.array_equal(whole, np.concatenate(parts, 1))


def test_q_values_of_many_states_equal_them_one_by_one_and_in_chunks():
    params = [p[:1] for p in init_params([3], [4, 64, 64, 2])]
    states = _random((2000, 4), 9)
    whole = q_values(params, states)
    assert np.array_equal(whole, np.concatenate([q_values(params, s[None]) for s in states[:300]]
                                                + [q_values(params, states[300:])]))
    assert np.array_equal(whole, np.concatenate([q_values(params, states[i:i + 64])
                                                 for i in range(0, 2000, 64)]))


@pytest.mark.parametrize("bad", [np.zeros((2, 3, 4)), torch.zeros((2, 3, 4), dtype=torch.float64),
                                 torch.zeros((3, 4))])
def test_a_wrong_dtype_or_rank_is_refused_naming_it(bad):
    bad = torch.as_tensor(bad)
    with pytest.raises(ValueError, match="must be a float32 tensor"):
        bmm(bad, torch.zeros((2, 4, 5)))


def test_shapes_that_do_not_multiply_are_refused():
    with pytest.raises(ValueError, match="do not multiply"):
        bmm(torch.zeros((2, 3, 4)), torch.zeros((2, 5, 5)))


@pytest.mark.parametrize("sizes", [[4, 64, 64, 2], [3, 5], [7, 9, 1, 6, 3]])
def test_the_one_call_mlp_equals_the_products_layer_by_layer(sizes):
    """`mlp_rows` (the acting step) against `forward` (baddbmm, then torch's relu), seed by seed,
    on inputs that include huge values, zeros and a nan."""
    seeds = list(range(6))
    layers = init_params(seeds, sizes)
    flat = torch.cat([p.flatten(1) for p in layers], 1).numpy()
    x = _random((len(seeds), sizes[0]), 12) * np.float32(3)
    x[1] = 0
    x[2, 0] = np.float32(3e38)
    x[3, -1] = np.nan
    got = mlp_rows(flat, flat_layout(sizes), x)
    want = forward(layers, torch.from_numpy(x)[:, None, :])[:, 0].numpy()
    assert np.array_equal(got.view(np.int32), want.view(np.int32))


def test_the_flat_layout_is_each_layer_w_then_b_in_the_order_of_init_params():
    """The layout's columns against `init_params`' layers concatenated (what `StackedDQN.flat`
    is), marked layer by layer."""
    sizes = [3, 5, 2]
    layers = init_params([0], sizes)
    for k, p in enumerate(layers):
        p.fill_(k)
    flat = torch.cat([p.flatten(1) for p in layers], 1)[0].numpy()
    assert flat_layout(sizes).tolist() == [[0, 3, 5], [20, 5, 2]]
    for layer, (start, fan_in, fan_out) in enumerate(flat_layout(sizes)):
        end = start + fan_in * fan_out
        assert (flat[start:end] == 2 * layer).all()
        assert (flat[end:end + fan_out] == 2 * layer + 1).all()
    assert flat_layout(sizes)[-1, 0] + (5 + 1) * 2 == len(flat)  # nothing after the last b


@pytest.mark.parametrize("sizes", [[4], [4, 0, 2], [[4, 2]]])
def test_a_flat_layout_of_bad_widths_is_refused_naming_them(sizes):
    with pytest.raises(ValueError, match="layer widths must be two or more positive ints"):
        flat_layout(sizes)


def test_the_one_call_mlp_names_widths_that_do_not_fit():
    flat = np.zeros((2, 10), np.float32)
    with pytest.raises(ValueError, match=r"flat needs 13 columns"):
        mlp_rows(flat, flat_layout([2, 3, 1]), np.zeros((2, 2), np.float32))
    with pytest.raises(ValueError, match="float32"):
        mlp_rows(np.zeros((2, 13), np.float32), flat_layout([2, 3, 1]), np.zeros((2, 2)))
