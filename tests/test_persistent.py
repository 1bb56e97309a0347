"""Jitted programs kept across processes: stored once, loaded instead of traced, same results."""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_tamp import persistent


class Out(NamedTuple):
    total: jax.Array
    scaled: jax.Array


def _fun(x, y, scale: float):
    return Out(jnp.sum(x * y["w"]), x * scale)


def _with_callback(x):
    jax.debug.callback(lambda v: None, x)
    return x + 1


@pytest.fixture
def store(tmp_path, monkeypatch):
    monkeypatch.setenv("MJX_TAMP_JAX_CACHE", str(tmp_path))
    old = jax.config.jax_compilation_cache_dir
    monkeypatch.setattr("mjx_tamp.sim.cache._enabled", None)
    yield tmp_path
    jax.config.update("jax_compilation_cache_dir", old)
    monkeypatch.setattr("mjx_tamp.sim.cache._enabled", None)


def _args(n=4):
    x = np.linspace(0.0, 1.0, n, dtype=np.float32)
    return x, {"w": np.arange(n, dtype=np.float32)}


def test_a_second_instance_loads_the_program_and_gives_the_same_values(store):
    first = persistent.PersistentJit(_fun, ("scale",))
    a = first(*_args(), scale=2.0)
    assert isinstance(a, Out) and first.exported == 1 and first.loaded == 0
    files = list(persistent.store_dir().glob("*.bin"))
    assert len(files) == 1
    again = persistent.PersistentJit(_fun, ("scale",))  # as a fresh process would
    b = again(*_args(), scale=2.0)
    assert again.loaded == 1 and again.exported == 0
    for u, v in zip(a, b, strict=True):
        np.testing.assert_array_equal(np.asarray(u), np.asarray(v))
    plain = jax.jit(functools.partial(_fun, scale=2.0))(*_args())
    np.testing.assert_allclose(np.asarray(b.total), np.asarray(plain.total), rtol=1e-6)


def test_new_shapes_and_static_values_are_stored_apart(store):
    f = persistent.PersistentJit(_fun, ("scale",))
    f(*_args(4), scale=2.0)
    f(*_args(4), scale=2.0)
    f(*_args(8), scale=2.0)
    f(*_args(4), scale=3.0)
    assert f.exported == 3 and len(list(persistent.store_dir().glob("*.bin"))) == 3
    np.testing.assert_allclose(np.asarray(f(*_args(4), scale=3.0).scaled), _args(4)[0] * 3)


def test_a_damaged_file_is_traced_anew_and_replaced(store):
    persistent.PersistentJit(_fun, ("scale",))(*_args(), scale=2.0)
    (path,) = persistent.store_dir().glob("*.bin")
    path.write_bytes(b"not a program")
    f = persistent.PersistentJit(_fun, ("scale",))
    out = f(*_args(), scale=2.0)
    assert f.exported == 1 and f.loaded == 0
    assert float(out.total) == pytest.approx(float(np.dot(*_args()[:1], _args()[1]["w"])))
    assert persistent.PersistentJit(_fun, ("scale",))(*_args(), scale=2.0) is not None
    assert path.read_bytes() != b"not a program"


def test_with_the_cache_off_nothing_is_written(tmp_path, monkeypatch):
    monkeypatch.setenv("MJX_TAMP_JAX_CACHE", "off")
    monkeypatch.setattr("mjx_tamp.sim.cache._enabled", None)
    f = persistent.PersistentJit(_fun, ("scale",))
    assert float(f(*_args(), scale=1.0).total) > 0 and f.exported == 1
    assert persistent.store_dir() is None and not list(tmp_path.iterdir())


def test_a_function_export_cannot_carry_runs_jitted(store):
    f = persistent.PersistentJit(_with_callback)
    np.testing.assert_array_equal(np.asarray(f(np.ones(3, np.float32))), 2.0)
    assert f.exported == 0 and not list(persistent.store_dir().glob("*.bin"))


def test_the_fingerprint_covers_the_project_sources():
    fp = persistent.source_fingerprint()
    assert len(fp) == 64 and fp == persistent.source_fingerprint()
