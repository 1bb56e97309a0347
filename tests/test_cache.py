"""Where JAX's persistent compilation cache lives."""

from mjx_tamp.sim.cache import ENV_VAR, cache_dir, host_tag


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
