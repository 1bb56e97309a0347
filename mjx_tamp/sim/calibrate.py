"""``auto``'s backend choice by measurement: the batch size above which MJX beats native MuJoCo on
this machine, for this scene's structure, cached on disk.

A rollout's cost on each backend is modelled from a short measurement of the same call (a hold
at the scene's initial state with the shortest settle, so every sample runs the same steps):

- native: ``seconds(b) = a + s * b``, fitted to two batch sizes (one and four per native thread);
  ``mujoco.rollout`` spreads samples over its threads, so the cost grows linearly past them;
- MJX: ``seconds(b) = ceil(b / chunk) * t_chunk``: one compiled chunk of ``chunk`` samples (the
  MJX backend's default) costs ``t_chunk`` whatever its fill, a smaller batch runs padded.

MJX is chosen for a batch where its modelled time is the smaller; the crossover is the smallest
power-of-two batch where it is. Native timing is cheap (a second or two) and is taken when
needed. MJX timing needs a compile (tens of seconds on a CPU): it is taken only on a machine with
an accelerator, or when asked (``python -m mjx_tamp.sim.calibrate --mjx``); a CPU-only machine
without a cached MJX measurement uses native and says so, without compiling anything.

The measurements are kept in ``$MJX_TAMP_CALIBRATION`` (a JSON file; default
``$XDG_CACHE_HOME/mjx_tamp/backend_calibration.json``), one entry per machine (CPU tag,
accelerator, jax and mujoco versions) and scene structure (:func:`scene_key`), written atomically.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import hashlib
import importlib.metadata
import json
import logging
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from mjx_tamp.sim.cache import host_tag

ENV_VAR = "MJX_TAMP_CALIBRATION"
VERSION = 1
MJX_CHUNK = 256
"""Samples per compiled MJX chunk in the measurement: the MJX backend's default chunk."""
MAX_BATCH = 1 << 16
_log = logging.getLogger(__name__)
_MEMO: dict = {}
"""Entries read or measured in this process, so that ``auto`` reads the file once per scene."""


@dataclasses.dataclass(frozen=True)
class Measurement:
    """Seconds per call of the calibration rollout on one machine and scene structure.

    ``native``: ((batch, seconds), ...) of native rollouts; ``mjx_chunk_s``: seconds of one MJX
    chunk of ``mjx_chunk`` samples (None: not measured); ``mjx_compile_s``: its compile.
    """

    native: tuple[tuple[int, float], ...] = ()
    mjx_chunk_s: float | None = None
    mjx_chunk: int = MJX_CHUNK
    mjx_compile_s: float | None = None
    measured: str | None = None

    def native_s(self, batch: int) -> float:
        """Modelled native seconds for ``batch`` samples: a line through the measured points
        (one point: proportional to the batch)."""
        pts = sorted(self.native)
        if not pts:
            raise ValueError("no native measurement")
        if len(pts) == 1:
            b, s = pts[0]
            return s * batch / b
        (b0, s0), (b1, s1) = pts[0], pts[-1]
        slope = max((s1 - s0) / (b1 - b0), 0.0) if b1 != b0 else s1 / b1
        return max(s0 + slope * (batch - b0), s0 * min(1.0, batch / b0))

    def mjx_s(self, batch: int) -> float | None:
        """Modelled MJX seconds for ``batch`` samples (None without an MJX measurement)."""
        if self.mjx_chunk_s is None:
            return None
        return math.ceil(batch / self.mjx_chunk) * self.mjx_chunk_s

    def crossover(self) -> int | None:
        """The smallest power-of-two batch (up to 65,536) at which MJX is modelled faster."""
        if self.mjx_chunk_s is None or not self.native:
            return None
        b = 1
        while b <= MAX_BATCH:
            if self.mjx_s(b) < self.native_s(b):
                return b
            b *= 2
        return None

    def to_json(self) -> dict:
        return {"native": [list(p) for p in self.native], "mjx_chunk_s": self.mjx_chunk_s,
                "mjx_chunk": self.mjx_chunk, "mjx_compile_s": self.mjx_compile_s,
                "measured": self.measured, "crossover": self.crossover()}

    @classmethod
    def from_json(cls, d: dict) -> Measurement:
        return cls(tuple((int(b), float(s)) for b, s in d.get("native", ())),
                   d.get("mjx_chunk_s"), int(d.get("mjx_chunk", MJX_CHUNK)),
                   d.get("mjx_compile_s"), d.get("measured"))


def decide(batch: int, m: Measurement, accelerator: str | None) -> tuple[str, str]:
    """('mjx' or 'mujoco', why) for a call of ``batch`` samples from measurement ``m``.

    Pure: no measuring, no compiling. Without an MJX measurement, native (the caller measures
    MJX first where that is allowed: with an accelerator)."""
    where = f"on {accelerator}" if accelerator else "on this CPU"
    if m.mjx_chunk_s is None:
        return "mujoco", (f"no MJX measurement cached for this scene structure {where}; a "
                          "CPU-only machine does not compile MJX to find out (python -m "
                          "mjx_tamp.sim.calibrate --mjx measures it)" if accelerator is None
                          else f"no MJX measurement cached {where}")
    if not m.native:
        return "mjx", f"no native measurement cached {where}"
    t_mjx, t_nat = m.mjx_s(batch), m.native_s(batch)
    cross = m.crossover()
    above = f"MJX wins from batch {cross}" if cross else "MJX never wins up to 65536"
    b = "mjx" if t_mjx < t_nat else "mujoco"
    return b, (f"batch {batch} {where}: measured MJX {t_mjx:.3g} s vs native {t_nat:.3g} s "
               f"({above})")


# ----------------------------------------------------------------------------------------------
# The cache


def cache_path() -> Path:
    v = os.environ.get(ENV_VAR)
    if v:
        return Path(v).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "mjx_tamp" / "backend_calibration.json"


def _version(p: str) -> str:
    try:
        return importlib.metadata.version(p)
    except importlib.metadata.PackageNotFoundError:
        return "none"


def accelerator() -> str | None:
    """The first accelerator's platform and kind, or None on a CPU-only machine."""
    import jax

    accel = [d for d in jax.devices() if d.platform != "cpu"]
    return f"{accel[0].platform}: {accel[0].device_kind}" if accel else None


def machine_key(accel: str | None) -> str:
    """This machine: its CPU tag, accelerator, core count and the jax, jaxlib, mujoco versions."""
    return (f"{host_tag()}|{accel or 'cpu'}|{os.cpu_count()} cores|jax {_version('jax')}|"
            f"jaxlib {_version('jaxlib')}|mujoco {_version('mujoco')}")


def scene_key(scene) -> str:
    """The scene's structure, as the MJX compile sees it: sizes, geom types, the MJX collision
    model's pairs and contact cap, timestep and solver iterations (not poses or masses)."""
    mc = scene.collision_model()
    m = mc.model
    parts = (m.nq, m.nv, m.nu, m.ngeom, tuple(int(t) for t in m.geom_type), mc.pairs,
             tuple(float(x) for x in m.numeric_data), float(m.opt.timestep),
             int(m.opt.iterations), int(m.opt.ls_iterations))
    return hashlib.sha1(repr(parts).encode()).hexdigest()[:16]


def load() -> dict:
    """Every cached entry ({key: measurement json}); none when absent or unreadable."""
    path = cache_path()
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    if data.get("version") != VERSION:
        return {}
    return data.get("entries", {})


def store(key: str, m: Measurement) -> None:
    """Writes entry ``key`` (atomically: a temporary file renamed over the cache)."""
    path = cache_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    entries = load()
    entries[key] = m.to_json()
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump({"version": VERSION, "entries": entries}, f, indent=1, sort_keys=True)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def cached(scene, accel: str | None) -> Measurement:
    d = load().get(f"{machine_key(accel)}|{scene_key(scene)}")
    return Measurement() if d is None else Measurement.from_json(d)


# ----------------------------------------------------------------------------------------------
# Measuring


def calibration_call(scene, batch: int):
    """The calibration rollout: every sample holds the arm at the scene's initial state for the
    shortest settle (two rest tests), the same steps on both backends."""
    from mjx_tamp.sim import operators as ops
    from mjx_tamp.sim.state import State

    q0 = scene.initial_qpos()
    start = State(np.repeat(q0[None], batch, 0), np.zeros((batch, scene.nv)))
    timing = ops.Timing(hold_s=0.1, settle_max_s=0.1)
    return ops.move(scene, start, q0[scene.arm_qpos_adr][None, None], timing=timing)


def measure_native(scene) -> tuple[tuple[int, float], ...]:
    """Native seconds at one and four samples per native thread (best of two each)."""
    from mjx_tamp.sim.rollout import native_rollout, native_threads

    n = native_threads()
    out = []
    for b in (n, 4 * n):
        call = calibration_call(scene, b)
        native_rollout(scene, call, progress=False)  # builds the model and thread pool
        best = min(_timed(lambda c=call: native_rollout(scene, c, progress=False))
                   for _ in range(2))
        out.append((b, best))
    return tuple(out)


def measure_mjx(scene, chunk: int = MJX_CHUNK) -> tuple[float, float]:
    """(seconds of one MJX chunk of ``chunk`` samples, its compile seconds)."""
    from mjx_tamp.sim.rollout import mjx_rollout

    call = calibration_call(scene, chunk)
    r = mjx_rollout(scene, call, chunk=chunk, shrink=False, progress=False)
    best = min(_timed(lambda: mjx_rollout(scene, call, chunk=chunk, shrink=False,
                                          progress=False)) for _ in range(2))
    return best, r.compile_s


def _timed(f) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def calibrate(scene, mjx: bool | None = None) -> Measurement:
    """The cached measurement for ``scene`` on this machine, completed where missing: native
    always (cheap); MJX when ``mjx`` is True, or None and an accelerator is present. Stores
    what it measured."""
    accel = accelerator()
    key = f"{machine_key(accel)}|{scene_key(scene)}"
    want_mjx = (accel is not None) if mjx is None else mjx
    m = _MEMO.get(key)
    if m is not None and (m.mjx_chunk_s is not None or not want_mjx):
        return m
    m = cached(scene, accel)
    changed = False
    if want_mjx and m.mjx_chunk_s is None:
        chunk_s, compile_s = measure_mjx(scene)
        m = dataclasses.replace(m, mjx_chunk_s=chunk_s, mjx_compile_s=compile_s)
        changed = True
    if m.mjx_chunk_s is not None and not m.native:
        m = dataclasses.replace(m, native=measure_native(scene))
        changed = True
    if changed:
        m = dataclasses.replace(m, measured=datetime.datetime.now(
            datetime.timezone.utc).isoformat(timespec="seconds"))
        store(key, m)
        _log.info("calibrated the rollout backends for this scene structure: native %s, MJX "
                  "chunk of %d %s s (crossover %s)",
                  ", ".join(f"{b}: {s:.3g} s" for b, s in m.native), m.mjx_chunk,
                  f"{m.mjx_chunk_s:.3g}", m.crossover())
    _MEMO[key] = m
    return m


def choose(scene, batch: int) -> tuple[str, str]:
    """('mjx' or 'mujoco', why) for a rollout of ``batch`` samples of ``scene`` on this
    machine: :func:`calibrate` (cached; MJX measured only with an accelerator), then
    :func:`decide`."""
    accel = accelerator()
    return decide(batch, calibrate(scene), accel)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="measure and cache auto's backend crossover")
    ap.add_argument("--env", default="hook", help="environment (its first variant, seed 0)")
    ap.add_argument("--mjx", action="store_true",
                    help="measure MJX even on a CPU-only machine (a compile)")
    ap.add_argument("--redo", action="store_true", help="forget this entry first")
    args = ap.parse_args(argv)
    import envs

    logging.basicConfig(level=logging.INFO, format="%(message)s")
    scene = envs.make(args.env, None, 0).scene
    accel = accelerator()
    key = f"{machine_key(accel)}|{scene_key(scene)}"
    if args.redo:
        store(key, Measurement())
        _MEMO.pop(key, None)
    m = calibrate(scene, mjx=True if args.mjx else None)
    print(json.dumps({"env": args.env, "key": key, "cache": str(cache_path()),
                      **m.to_json()}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
