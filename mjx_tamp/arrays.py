"""Host arrays onto the device without compiling a program for each shape.

``jnp.asarray(x, jnp.float32)`` of a NumPy array runs a conversion program (with jax 0.10, a
``stage`` program too) compiled, or loaded from the persistent cache, once per shape and dtype:
a solve made tens of them, each about 20 ms to load in a fresh process. Converting with NumPy
and transferring with ``jax.device_put`` compiles nothing; NumPy rounds float64 to float32 as
XLA does.
"""

from __future__ import annotations

import jax
import numpy as np


def f32(x) -> jax.Array:
    """``x`` (array-like) as a float32 device array."""
    return jax.device_put(np.asarray(x, np.float32))


def i32(x) -> jax.Array:
    """``x`` (array-like) as an int32 device array."""
    return jax.device_put(np.asarray(x, np.int32))
