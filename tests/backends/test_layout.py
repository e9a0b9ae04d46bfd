"""The C MuJoCo loop's packed carry: a pytree of batched arrays in one array per dtype and
back, exactly, on the host and inside a jitted program."""

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mjx_regrasp.backends.c_mujoco import Layout

DTYPES = (np.float32, np.int32, np.uint32, np.bool_)
shapes = st.lists(st.integers(0, 3), min_size=0, max_size=2).map(tuple)


def _tree(leaves, batch, seed):
    rng = np.random.default_rng(seed)
    arrays = [(rng.standard_normal((batch, *shape)) * 1e3).astype(dtype) for shape, dtype in leaves]
    return {"a": arrays[: len(arrays) // 2], "b": tuple(arrays[len(arrays) // 2:])}


@settings(max_examples=40, deadline=None)
@given(leaves=st.lists(st.tuples(shapes, st.sampled_from(DTYPES)), min_size=1, max_size=8),
       batch=st.integers(1, 4), seed=st.integers(0, 2**16))
def test_pack_then_unpack_gives_the_tree_back_bit_for_bit(leaves, batch, seed):
    tree = _tree(leaves, batch, seed)
    layout = Layout.of(tree)
    flat = layout.pack(tree, np)
    assert len(flat) == len({np.dtype(d).name for _, d in leaves})  # one array per dtype
    assert all(a.shape[0] == batch for a in flat.values())
    back = layout.unpack(flat)
    assert jax.tree.structure(back) == jax.tree.structure(tree)
    for x, y in zip(jax.tree.leaves(tree), jax.tree.leaves(back), strict=True):
        assert x.dtype == y.dtype and x.shape == y.shape
        np.testing.assert_array_equal(x, y)


def test_a_jitted_round_trip_keeps_the_values_and_any_batch_size_shares_the_layout():
    tree = _tree([((3,), np.float32), ((), np.bool_), ((2, 2), np.uint32), ((0,), np.float32)], 5, 0)
    layout = Layout.of(tree)
    double = jax.jit(lambda flat: layout.pack(jax.tree.map(lambda x: x * 2 if x.dtype != bool else ~x,
                                                           layout.unpack(flat))))
    out = layout.unpack(jax.tree.map(np.asarray, double(layout.pack(tree, np))))
    for x, y in zip(jax.tree.leaves(tree), jax.tree.leaves(out), strict=True):
        np.testing.assert_array_equal(x * 2 if x.dtype != bool else ~x, y)
    one = jax.tree.map(lambda x: x[:1], tree)
    assert Layout.of(one) == layout  # per-episode shapes: the batch size does not enter
    assert jax.tree.map(jnp.shape, layout.unpack(layout.pack(one, np))) == jax.tree.map(jnp.shape, one)
