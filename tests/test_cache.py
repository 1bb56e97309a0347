"""Where JAX's persistent compilation cache lives."""

import pytest

from mjx_tamp.errors import ConfigError
from mjx_tamp.sim.cache import ENV_VAR, WRITE_MJX_VAR, cache_dir, host_tag, writes_mjx


def test_the_cache_is_kept_per_host_cpu_and_can_be_turned_off(monkeypatch, tmp_path):
    monkeypatch.setenv(ENV_VAR, str(tmp_path))
    # executables compiled for one CPU's instructions must not load on another
    assert cache_dir() == tmp_path / host_tag()
    assert host_tag() and "/" not in host_tag()
    for off in ("off", "0", "none"):
        monkeypatch.setenv(ENV_VAR, off)
        assert cache_dir() is None
    monkeypatch.delenv(ENV_VAR)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_dir() == tmp_path / "mjx_tamp" / "jax" / host_tag()


def test_mjx_executables_are_kept_out_on_the_cpu_unless_asked_for(monkeypatch):
    # serialising them segfaulted inside jaxlib in long cold-cache processes on the CPU
    monkeypatch.delenv(WRITE_MJX_VAR, raising=False)
    assert not writes_mjx()  # the tests run on the CPU backend
    monkeypatch.setenv(WRITE_MJX_VAR, "1")
    assert writes_mjx()
    monkeypatch.setenv(WRITE_MJX_VAR, "0")
    assert not writes_mjx()
    monkeypatch.setenv(WRITE_MJX_VAR, "yes")
    with pytest.raises(ConfigError, match="must be 0 or 1"):
        writes_mjx()
