"""Random-key splits and folds as one compiled program each.

``jax.random.split(key)`` called outside ``jit`` runs two programs (the split and the unstack of
its result) and ``jax.random.fold_in(jax.random.PRNGKey(seed), d)`` four, each loaded from the
persistent cache in a fresh process; these run the same maths as one stored program
(:func:`mjx_tamp.persistent.persistent_jit`), so their keys are the same as
``jax.random``'s.
"""

from __future__ import annotations

import jax

from mjx_tamp.persistent import persistent_jit


@persistent_jit(static_argnames=("n",))
def split(key: jax.Array, n: int = 2) -> tuple[jax.Array, ...]:
    """``jax.random.split(key, n)`` as a tuple of ``n`` keys."""
    return tuple(jax.random.split(key, n))


@persistent_jit
def seeded(seed: jax.Array, data: jax.Array) -> jax.Array:
    """``jax.random.fold_in(jax.random.PRNGKey(seed), data)``."""
    return jax.random.fold_in(jax.random.PRNGKey(seed), data)


@persistent_jit
def fold_in(key: jax.Array, data: jax.Array) -> jax.Array:
    """``jax.random.fold_in(key, data)``."""
    return jax.random.fold_in(key, data)


@persistent_jit
def key(seed: jax.Array) -> jax.Array:
    """``jax.random.PRNGKey(seed)``."""
    return jax.random.PRNGKey(seed)
