"""Lowered programs kept across processes, so that a repeated command skips JAX's trace.

The persistent compilation cache (:func:`cooptele._engine.enable_compilation_cache`)
saves XLA's compile, but every new process still traces the Python and lowers it to
StableHLO before XLA is asked for anything: for a batch of missions that is 15-20 s on
the 2-core CPU, most of a warm ``cooptele sweep``. :func:`compile` keeps the lowered
program (``jax.export`` of the function on its flattened arguments, serialised, with the
structure of its results) in ``programs/`` of the cache folder, under a hash of
everything it depends on:

* the caller's ``key`` (for the batch engine: every grid point's resolved scenario and
  the sweep's fields that reach the program), which must name whatever the function
  closes over;
* the arguments' structure (static fields included), shapes, dtypes and shardings, the
  devices (platform, kind, count);
* the source of every ``cooptele`` module, the versions of jax, jaxlib, mujoco and
  mujoco-mjx, and the JAX settings that change a trace (x64, the PRNG implementation,
  the default matmul precision).

Every program is called as exported (``Exported.call``), kept or not: XLA compiles
that call a little differently from the traced function (last-ulp differences in
float64 on the CPU), so results depend neither on the cache being on nor on the program
having been read back (``tests/test_programs.py``). XLA's compile of it is served by the
persistent cache. ``programs/`` holds at most a tenth of the cache's bound
(``COOPTELE_CACHE_MAX_MB``; :func:`prune` deletes the least recently used first); the
cache folder, or ``programs/`` in it, can be deleted at will. With the cache off
(``COOPTELE_CACHE_DIR=off``) or without ``flatbuffers`` (serialisation) nothing is
kept; a function ``jax.export`` refuses compiles as ``jax.jit(fn).lower(*args).compile()`` would.
"""

from __future__ import annotations

import enum
import functools
import hashlib
import json
import os
import pickle
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

SUFFIX = ".jaxexport"
TRITON = "__gpu$xla.gpu.triton"


def folder() -> Path | None:
    """Where lowered programs are kept: ``programs/`` beside the compiled ones (None: off)."""
    base = jax.config.jax_compilation_cache_dir
    return Path(base) / "programs" if base else None


@functools.cache
def code_hash() -> str:
    """Hash of the source of every module of the installed cooptele package."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


@functools.cache
def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {"jax": jax.__version__}
    for pkg in ("jaxlib", "mujoco", "mujoco-mjx"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


def _leaf(x):
    return x if hasattr(x, "shape") else jax.numpy.asarray(x)


def _aval(x) -> tuple:
    sharding = getattr(x, "sharding", None)
    return tuple(x.shape), str(x.dtype), (str(sharding) if sharding is not None else None)


def signature(args) -> tuple:
    """What a compiled program is specific to: the arguments' structure and avals."""
    return jax.tree.structure(args), tuple(_aval(_leaf(a)) for a in jax.tree.leaves(args))


def _canonical(x):
    """A description of a pytree structure, static fields included, that depends on their
    values only (MJX keeps NumPy arrays there, whose repr is an address and whose pickle
    depends on what was shared)."""
    if isinstance(x, jax.tree_util.PyTreeDef):
        data = x.node_data()
        if data is None:
            return "*"
        return [_canonical(data[0]), _canonical(data[1]), [_canonical(c) for c in x.children()]]
    if isinstance(x, type):
        return f"{x.__module__}.{x.__qualname__}"
    if isinstance(x, np.ndarray):
        return ["ndarray", x.dtype.str, list(x.shape), hashlib.sha256(np.ascontiguousarray(x).tobytes()).hexdigest()]
    if isinstance(x, (list, tuple)):
        return [type(x).__name__, [_canonical(v) for v in x]]
    if isinstance(x, dict):
        return ["dict", sorted([str(k), _canonical(v)] for k, v in x.items())]
    if x is None or isinstance(x, (str, int, float, bool)):
        return x
    if isinstance(x, enum.Enum):
        return [_canonical(type(x)), _canonical(x.value)]
    slots = getattr(type(x), "__slots__", ())
    fields = {k: getattr(x, k) for k in ([slots] if isinstance(slots, str) else slots) if hasattr(x, k)}
    fields.update(getattr(x, "__dict__", {}))
    return [_canonical(type(x)), _canonical(fields) if fields else repr(x)]


def digest(key, args) -> str:
    """The program's name in the store: a hash of ``key``, the arguments, devices, code and
    versions (see the module docstring)."""
    devices = jax.devices()
    tree, avals = signature(args)
    body = {
        "key": key,
        "tree": _canonical(tree),  # with the static fields' values
        "args": avals,
        "devices": [jax.default_backend(), sorted({d.device_kind for d in devices}), len(devices)],
        "code": code_hash(),
        "versions": _versions(),
        "config": [bool(jax.config.jax_enable_x64), str(jax.config.jax_default_prng_impl),
                   str(jax.config.jax_default_matmul_precision)],
    }
    return hashlib.sha256(json.dumps(body, sort_keys=True, default=str).encode()).hexdigest()[:32]


class Compiled:
    """A kept program, compiled: called on the arguments' pytree, returns the results' pytree."""

    def __init__(self, compiled, out_tree):
        self._compiled, self._out_tree = compiled, out_tree

    def __call__(self, *args):
        return jax.tree.unflatten(self._out_tree, self._compiled(*jax.tree.leaves(args)))

    def __getattr__(self, name):  # memory_analysis, as_text, ... of the compiled program
        return getattr(self._compiled, name)


def _export(jitted, args):
    """(Exported of ``jitted`` on the flattened ``args``, the results' structure), or None."""
    try:
        from jax import export

        in_tree = jax.tree.structure(args)
        out_tree = []

        def flat(*leaves):
            out, tree = jax.tree.flatten(jitted(*jax.tree.unflatten(in_tree, leaves)))
            out_tree.append(tree)
            return out

        # Pallas kernels on the GPU (an allocator option) are Triton calls, which jax.export
        # does not promise to load in other versions; the store is keyed on the versions.
        exported = export.export(jax.jit(flat), disabled_checks=[export.DisabledSafetyCheck.custom_call(TRITON)])(
            *jax.tree.leaves(args))
        return exported, out_tree[0]
    except Exception:  # noqa: BLE001 - not exportable: lowered as usual
        return None


def _load(path: Path):
    try:
        from jax import export

        out_tree, blob = pickle.loads(path.read_bytes())
        kept = export.deserialize(bytearray(blob)), out_tree
    except Exception:  # noqa: BLE001 - absent, unreadable, or written by other code: trace again
        return None
    try:
        os.utime(path)  # last used now: the store evicts the least recently used first
    except OSError:
        pass
    return kept


def budget() -> int:
    """Bytes the store may hold: a tenth of the compilation cache's bound (-1: unbounded)."""
    total = int(jax.config.jax_compilation_cache_max_size)
    return -1 if total < 0 else total // 10


def prune(where: Path, limit: int, keep: Path | None = None) -> list[Path]:
    """Delete the least recently used programs in ``where`` until they hold at most
    ``limit`` bytes (``keep``, the one just written, stays); returns those deleted."""
    if limit < 0:
        return []
    entries = []
    for p in where.glob("*" + SUFFIX):
        try:
            st = p.stat()
        except OSError:  # deleted by another process meanwhile
            continue
        entries.append((st.st_mtime, st.st_size, p))
    total = sum(size for _, size, _ in entries)
    gone = []
    for _, size, p in sorted(entries, key=lambda e: e[0]):
        if total <= limit:
            break
        if p == keep:
            continue
        try:
            p.unlink()
        except OSError:
            continue
        total -= size
        gone.append(p)
    return gone


def _save(path: Path, kept) -> None:
    exported, out_tree = kept
    try:
        blob = pickle.dumps((out_tree, exported.serialize()))
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(blob)
        os.replace(tmp, path)
    except Exception:  # noqa: BLE001 - not serialisable (flatbuffers absent) or unwritable: this process only
        pass


def compile(fn, args: tuple, key, timing: dict | None = None):  # noqa: A001 - jax's word for it
    """``jax.jit(fn)`` lowered and compiled for ``args``, its lowering kept on disk under
    ``key`` (module docstring). Returns the compiled callable; adds the seconds of the
    trace and lowering to ``timing["lower_s"]`` and of XLA's compile (or its load from the
    persistent cache) to ``timing["compile_s"]``."""
    timing = {} if timing is None else timing
    jitted = fn if hasattr(fn, "lower") else jax.jit(fn)
    t0 = time.perf_counter()
    where = folder()
    path = None if where is None else where / (digest(key, args) + SUFFIX)
    kept = _load(path) if path is not None and path.exists() else None
    if kept is None:
        # exported whether or not it is kept: XLA compiles the exported call a little
        # differently from the traced function (last-ulp differences in float64), and a
        # result must not depend on the cache being on
        kept = _export(jitted, args)
        if kept is not None and path is not None:
            _save(path, kept)
            prune(where, budget(), keep=path)
    if kept is not None:
        lowered = jax.jit(kept[0].call).lower(*jax.tree.leaves(args))
    else:
        lowered = jitted.lower(*args)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    timing["lower_s"] = timing.get("lower_s", 0.0) + t1 - t0
    timing["compile_s"] = timing.get("compile_s", 0.0) + time.perf_counter() - t1
    return Compiled(compiled, kept[1]) if kept is not None else compiled


class Program:
    """``fn`` compiled by :func:`compile` on its first call for each structure and shapes
    of the arguments (as ``jax.jit`` would; the lowering kept under ``key``). ``fn`` must
    read nothing but its arguments and what ``key`` names."""

    def __init__(self, fn, key):
        self.fn, self.key = jax.jit(fn), key
        self._compiled = {}
        self.timing = {}

    def __call__(self, *args):
        sig = signature(args)
        fn = self._compiled.get(sig)
        if fn is None:
            fn = self._compiled[sig] = compile(self.fn, args, self.key, self.timing)
        return fn(*args)
