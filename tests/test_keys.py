"""The stored key programs give jax.random's keys; host conversions match JAX's rounding."""

import jax
import jax.numpy as jnp
import numpy as np

from mjx_tamp import arrays, keys


def test_key_programs_give_the_keys_of_jax_random():
    k = jax.random.PRNGKey(11)
    for n in (2, 3):
        ours = keys.split(k, n)
        assert isinstance(ours, tuple) and len(ours) == n
        np.testing.assert_array_equal(np.stack(ours), np.asarray(jax.random.split(k, n)))
    for seed, data in ((0, 7919), (5, 3), (123, 0)):
        np.testing.assert_array_equal(
            np.asarray(keys.seeded(seed, data)),
            np.asarray(jax.random.fold_in(jax.random.PRNGKey(seed), data)))
        np.testing.assert_array_equal(np.asarray(keys.key(seed)),
                                      np.asarray(jax.random.PRNGKey(seed)))
    np.testing.assert_array_equal(np.asarray(keys.fold_in(k, 4)),
                                  np.asarray(jax.random.fold_in(k, 4)))


def test_host_conversion_rounds_as_jax_does():
    x = np.random.default_rng(0).normal(size=(64, 3)) * 1e3
    a = arrays.f32(x)
    assert a.dtype == jnp.float32 and isinstance(a, jax.Array)
    np.testing.assert_array_equal(np.asarray(a), np.asarray(jnp.asarray(x, jnp.float32)))
    assert arrays.i32(7).dtype == jnp.int32
