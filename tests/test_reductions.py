"""`replication.fast.reductions` sums as torch 2.13.0's CPU ``sum`` does, bit for bit."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings, strategies as st

import replication  # noqa: F401
from replication.fast.reductions import column_sums, row_square_sums


def _values(rng, shape, specials):
    x = rng.standard_normal(shape) * 10.0 ** rng.integers(-6, 4, size=shape)
    if specials:  # signed zeros, infinities and nans where they fall
        pick = rng.random(shape)
        x[pick < 0.02] = -0.0
        x[(pick > 0.5) & (pick < 0.501)] = np.inf
        x[(pick > 0.6) & (pick < 0.6005)] = np.nan
    return x.astype(np.float32)


def _same(ours, theirs):
    return np.array_equal(ours.view(np.int32), theirs.view(np.int32))


@settings(max_examples=150, deadline=None)
@given(rows=st.integers(1, 40), batch=st.sampled_from([1, 2, 5, 15, 16, 17, 33, 64, 100, 256, 300]),
       width=st.sampled_from([1, 2, 3, 4, 5, 7, 8, 9, 31, 32, 33, 64, 70, 256]),
       seed=st.integers(0, 2**32 - 1), specials=st.booleans())
def test_column_sums_are_torch_sum_over_the_middle_axis_bitwise(rows, batch, width, seed, specials):
    torch.set_num_threads(1)
    g = _values(np.random.default_rng(seed), (rows, batch, width), specials)
    out = np.empty((rows, width), np.float32)
    column_sums(g, out)
    assert _same(out, torch.from_numpy(g).sum(1).numpy())


@settings(max_examples=150, deadline=None)
@given(rows=st.integers(1, 40),
       size=st.sampled_from([1, 3, 7, 8, 9, 31, 32, 33, 100, 513, 2048, 4610, 17000, 70000]),
       seed=st.integers(0, 2**32 - 1), specials=st.booleans())
def test_row_square_sums_are_torch_pow_2_sum_over_the_last_axis_bitwise(rows, size, seed, specials):
    torch.set_num_threads(1)
    g = _values(np.random.default_rng(seed), (rows, size), specials)
    out = np.empty(rows, np.float32)
    row_square_sums(g, out)
    assert _same(out, torch.from_numpy(g).pow(2).sum(1).numpy())


def test_a_plain_running_sum_differs_from_torch_so_the_order_is_tested():
    """The cascade's order is visible: a left-to-right sum of the same terms differs."""
    g = _values(np.random.default_rng(0), (50, 4610), False)
    ours = np.empty(50, np.float32)
    row_square_sums(g, ours)
    running = np.array([np.add.accumulate(r * r, dtype=np.float32)[-1] for r in g])
    assert not _same(running, ours)
    with pytest.raises(AssertionError):
        assert _same(running, torch.from_numpy(g).pow(2).sum(1).numpy())
