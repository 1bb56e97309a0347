"""``auto``'s backend choice by measurement (:mod:`mjx_tamp.sim.calibrate`): the decision logic on
fake measurements, the cache, and that a CPU-only machine with an empty cache picks native
without compiling MJX. Nothing here compiles MJX."""

import json

import pytest

import envs
from mjx_tamp.sim import calibrate
from mjx_tamp.sim import rollout as ro
from mjx_tamp.sim.calibrate import Measurement, decide


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    path = tmp_path / "calibration.json"
    monkeypatch.setenv(calibrate.ENV_VAR, str(path))
    monkeypatch.setattr(calibrate, "_MEMO", {})
    return path


@pytest.fixture(scope="module")
def scene():
    return envs.make("hook", None, 0).scene


# Native: 0.1 s + 10 ms per sample; MJX: 1 s per chunk of 256 (crossover between 64 and 128).
FAKE = Measurement(native=((2, 0.12), (8, 0.18)), mjx_chunk_s=1.0, mjx_chunk=256)


def test_the_models_of_the_fake_measurement():
    assert FAKE.native_s(100) == pytest.approx(1.1)
    assert FAKE.mjx_s(100) == 1.0 and FAKE.mjx_s(257) == 2.0
    assert FAKE.crossover() == 128


@pytest.mark.parametrize("batch,want", [(1, "mujoco"), (16, "mujoco"), (64, "mujoco"),
                                        (128, "mjx"), (256, "mjx"), (4096, "mjx")])
def test_decide_picks_the_faster_at_the_batch(batch, want):
    b, why = decide(batch, FAKE, "gpu: H100")
    assert b == want
    assert f"batch {batch}" in why and "MJX wins from batch 128" in why


def test_mjx_that_never_wins_is_never_picked():
    slow = Measurement(native=((2, 0.01), (8, 0.04)), mjx_chunk_s=10.0)
    assert slow.crossover() is None
    assert all(decide(b, slow, None)[0] == "mujoco" for b in (1, 256, 1 << 16))
    assert "never wins" in decide(16, slow, None)[1]


def test_without_an_mjx_measurement_a_cpu_machine_uses_native_and_says_why():
    b, why = decide(4096, Measurement(native=((2, 0.1),)), None)
    assert b == "mujoco" and "does not compile MJX" in why


def test_a_cpu_machine_with_an_empty_cache_picks_native_without_compiling(cache, scene,
                                                                          monkeypatch):
    def no(*a, **k):
        raise AssertionError("measured MJX on a CPU-only machine")

    monkeypatch.setattr(calibrate, "measure_mjx", no)
    monkeypatch.setattr(calibrate, "measure_native", no)  # nothing to compare it with
    compiled = dict(ro._COMPILED)
    b, why = ro.choose_backend("auto", scene, 64)
    assert b is ro.Backend.MUJOCO and "no MJX measurement" in why
    assert ro._COMPILED == compiled
    assert not cache.exists()  # nothing measured, nothing written


def test_a_cached_mjx_measurement_is_completed_natively_and_decides(cache, scene, monkeypatch):
    accel = calibrate.accelerator()
    key = f"{calibrate.machine_key(accel)}|{calibrate.scene_key(scene)}"
    calibrate.store(key, Measurement(mjx_chunk_s=1.0))
    monkeypatch.setattr(calibrate, "measure_native", lambda sc: FAKE.native)
    assert ro.choose_backend("auto", scene, 16)[0] is ro.Backend.MUJOCO
    b, why = ro.choose_backend("auto", scene, 1024)
    assert b is ro.Backend.MJX and "measured MJX" in why
    data = json.loads(cache.read_text())
    entry = data["entries"][key]
    assert entry["crossover"] == 128 and entry["native"] == [[2, 0.12], [8, 0.18]]
    assert not list(cache.parent.glob("*.tmp"))  # the atomic write left no temporary file


def test_the_scene_key_is_the_structure_not_the_seed():
    a = calibrate.scene_key(envs.make("hook", None, 0).scene)
    assert a == calibrate.scene_key(envs.make("hook", None, 1).scene)
    assert a != calibrate.scene_key(envs.make("center_of_mass", None, 0).scene)


def test_an_unreadable_cache_counts_as_empty(cache):
    cache.write_text("{not json")
    assert calibrate.load() == {}
