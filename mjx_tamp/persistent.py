"""Jitted functions whose traced programs persist across processes.

JAX's persistent compilation cache keeps XLA's compiled executables, but every process still
traces each function and lowers it to StableHLO before it can look the executable up: in a
fresh ``mjx-tamp solve`` process that tracing and lowering was most of the planner's time
(IK's chunk solver alone took seconds). :func:`persistent_jit` is :func:`jax.jit` that also
keeps the lowered program: on the first call with new shapes it exports the function
(:mod:`jax.export`) and writes the serialised program next to the compilation cache; a later
process deserialises it instead of tracing, and XLA's compile of it is then a cache hit.

Every call, in the first process or a later one, runs the exported program (``Exported.call``),
so results are the same whether the program came from the disk or was just traced.

A stored program is found by a key of the function's name, the static arguments' ``repr``, the
tree structure, shapes and dtypes of the other arguments, the JAX, jaxlib, MuJoCo and Flax
versions, the backend, and a fingerprint of the project's source (every ``.py`` file of
``mjx_tamp``, ``envs`` and ``learn``): editing the code invalidates every stored program. Only
module-level functions of their arguments belong here: a value the function closes over is not
part of the key (pass it as an argument instead).
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import logging
import os
import pickle
import tempfile
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

_log = logging.getLogger(__name__)
_PACKAGES = ("mjx_tamp", "envs", "learn")
FORMAT = 1
"""Version of the stored file's layout (part of the key)."""


@functools.cache
def source_fingerprint() -> str:
    """A hash of every ``.py`` file of the project's packages (names and contents)."""
    import importlib.util

    h = hashlib.sha256()
    for pkg in _PACKAGES:
        spec = importlib.util.find_spec(pkg)
        if spec is None or not spec.submodule_search_locations:
            continue
        root = Path(next(iter(spec.submodule_search_locations)))
        for path in sorted(root.rglob("*.py")):
            h.update(str(path.relative_to(root.parent)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()


@functools.cache
def _versions() -> str:
    import importlib.metadata as md

    import jax

    names = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "flax")
    found = []
    for n in names:
        try:
            found.append(f"{n}={md.version(n)}")
        except md.PackageNotFoundError:
            found.append(f"{n}=-")
    return ";".join(found) + f";{jax.default_backend()};{jax.device_count()}"


def store_dir() -> Path | None:
    """Where exported programs are kept: ``exported/`` in :func:`mjx_tamp.sim.cache.cache_dir`
    (shared by every process: files are written whole, then renamed), or None when the cache
    is off (``MJX_TAMP_JAX_CACHE=off``)."""
    from .sim.cache import cache_dir, enable_compilation_cache

    if enable_compilation_cache() is None:
        return None
    d = cache_dir()
    return None if d is None else d / "exported"


def _aval(x) -> tuple:
    if isinstance(x, (bool, int, float, complex)) and not isinstance(x, np.generic):
        return ("py", type(x).__name__)
    import jax

    dtype = jax.dtypes.canonicalize_dtype(np.asarray(x).dtype if not hasattr(x, "dtype")
                                          else x.dtype)
    return (tuple(np.shape(x)), str(dtype), bool(getattr(x, "weak_type", False)))


class PersistentJit:
    """A jitted function whose lowered programs are stored on disk (see the module's text).
    Call it as the function; ``static_argnames`` are as for :func:`jax.jit`."""

    def __init__(self, fun: Callable, static_argnames: Sequence[str] = ()):
        self.fun = fun
        self.static_argnames = tuple(static_argnames)
        self._sig = inspect.signature(fun)
        self._calls: dict[tuple, tuple[Callable, Any]] = {}
        self._lock = threading.Lock()
        self.loaded = 0
        self.exported = 0
        functools.update_wrapper(self, fun)

    def __call__(self, *args, **kwargs):
        import jax

        bound = self._sig.bind(*args, **kwargs)
        bound.apply_defaults()
        static = {k: bound.arguments[k] for k in self.static_argnames if k in bound.arguments}
        dynamic = {k: v for k, v in bound.arguments.items() if k not in static}
        leaves, treedef = jax.tree_util.tree_flatten(dynamic)
        key = (treedef, tuple(_aval(x) for x in leaves), tuple(sorted(
            (k, repr(v)) for k, v in static.items())))
        entry = self._calls.get(key)
        if entry is None:
            with self._lock:
                entry = self._calls.get(key)
                if entry is None:
                    entry = self._calls[key] = self._prepare(key, treedef, leaves, static)
        call, out_tree = entry
        return jax.tree_util.tree_unflatten(out_tree, call(*leaves))

    def _name(self) -> str:
        return f"{self.fun.__module__}.{self.fun.__qualname__}"

    def _digest(self, key: tuple) -> str:
        treedef, avals, static = key
        text = repr((FORMAT, self._name(), str(treedef), avals, static,
                     _versions(), source_fingerprint()))
        return hashlib.sha256(text.encode()).hexdigest()[:32]

    def _prepare(self, key: tuple, treedef, leaves: list, static: dict):
        import jax
        from jax import export

        root = store_dir()
        path = None if root is None else root / f"{self._name()}-{self._digest(key)}.bin"
        if path is not None and path.exists():
            try:
                blob = pickle.loads(path.read_bytes())
                exp = export.deserialize(bytearray(blob["exported"]))
                out_tree = jax.tree_util.tree_structure(blob["out"])
                self.loaded += 1
                return jax.jit(exp.call), out_tree
            except Exception as e:  # a damaged or foreign file: trace anew and replace it
                _log.debug("could not load %s (%s); tracing %s", path, e, self._name())
        out_tree = None

        def flat(*xs):
            nonlocal out_tree
            out = self.fun(**jax.tree_util.tree_unflatten(treedef, xs), **static)
            flat_out, out_tree = jax.tree_util.tree_flatten(out)
            return flat_out

        try:
            exp = export.export(jax.jit(flat))(*leaves)
        except Exception as e:  # something export cannot carry (a host callback): plain jit
            _log.debug("%s is not exportable (%s); jitted per process", self._name(), e)
            return jax.jit(flat).lower(*leaves).compile(), out_tree
        self.exported += 1
        if path is not None:
            placeholder = jax.tree_util.tree_unflatten(out_tree, [0] * out_tree.num_leaves)
            _write(path, {"exported": bytes(exp.serialize()), "out": placeholder})
        return jax.jit(exp.call), out_tree


def _write(path: Path, blob: dict) -> None:
    """Writes ``blob`` atomically (a reader never sees half a file); a failure to write is
    logged, not raised: the program still runs in this process."""
    try:
        data = pickle.dumps(blob)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except (OSError, pickle.PicklingError) as e:
        _log.debug("could not store %s (%s)", path, e)


def persistent_jit(fun: Callable | None = None, *, static_argnames: Sequence[str] = ()):
    """:func:`jax.jit` with the lowered program kept across processes (:class:`PersistentJit`);
    a decorator, with or without arguments."""
    if fun is None:
        return functools.partial(persistent_jit, static_argnames=static_argnames)
    return PersistentJit(fun, static_argnames)


__all__ = ["FORMAT", "PersistentJit", "persistent_jit", "source_fingerprint", "store_dir"]
