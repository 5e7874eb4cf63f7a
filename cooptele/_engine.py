"""Import MJX once, without the notice it prints on stdout when Warp is not installed.

``mujoco.mjx`` tries ``import warp`` (an optional GPU back end that cooptele does not
use: it has no automatic differentiation) and prints ``Failed to import warp: No module
named 'warp'`` (and the same for ``mujoco_warp``) to stdout when it is absent. Those two
lines are dropped; anything else the import prints goes on to stderr, so a real failure
still shows.
"""

from __future__ import annotations

import contextlib
import ctypes.util
import io
import os
import sys

_EXPECTED = ("Failed to import warp: No module named 'warp'",
             "Failed to import mujoco_warp: No module named 'warp'")


def import_mjx():
    """``mujoco.mjx``, imported with the absent-Warp notice filtered out."""
    if "mujoco.mjx" in sys.modules:
        return sys.modules["mujoco.mjx"]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        from mujoco import mjx
    for line in buf.getvalue().splitlines():
        if line.strip() and line.strip() not in _EXPECTED:
            print(line, file=sys.stderr)
    return mjx


def headless_gl() -> None:
    """Offscreen rendering (``cooptele render``) without a display: MuJoCo picks its OpenGL
    back end from ``MUJOCO_GL`` when it is first imported, so EGL is chosen here, before
    that, where libEGL is installed and nobody chose otherwise."""
    if (sys.platform.startswith("linux") and "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY")
            and not os.environ.get("WAYLAND_DISPLAY") and ctypes.util.find_library("EGL") is not None):
        os.environ["MUJOCO_GL"] = "egl"


headless_gl()
mjx = import_mjx()


CACHE_MAX_MB = 4096  # the cache folder's default bound


def cache_max_bytes() -> int:
    """The compilation cache's bound in bytes: ``COOPTELE_CACHE_MAX_MB`` megabytes (default
    4096; ``-1``: unbounded). A value that is not a number is refused with one warning line
    naming the variable, and the default holds."""
    import os
    import warnings

    raw = os.environ.get("COOPTELE_CACHE_MAX_MB", "").strip()
    if not raw:
        return CACHE_MAX_MB << 20
    try:
        mb = float(raw)
    except ValueError:
        mb = None
    if mb is None or not (mb > 0 or mb == -1):
        warnings.warn(f"COOPTELE_CACHE_MAX_MB: expected megabytes > 0 or -1 (unbounded), got {raw!r}; "
                      f"using {CACHE_MAX_MB}", stacklevel=2)
        return CACHE_MAX_MB << 20
    return -1 if mb == -1 else int(mb * 2**20)


def enable_compilation_cache() -> str | None:
    """Turn on JAX's persistent compilation cache in a user cache folder; returns the folder.

    ``COOPTELE_CACHE_DIR`` names the folder (default ``$XDG_CACHE_HOME/cooptele/jax``, i.e.
    ``~/.cache/cooptele/jax``); ``COOPTELE_CACHE_DIR=off`` turns the cache off. A folder the
    user set for JAX itself (``JAX_COMPILATION_CACHE_DIR`` or ``jax.config``) is left alone.
    Compiled programs, small ones included, are reused across processes: a second
    ``cooptele`` command on the same shapes skips XLA's compile (and, for the programs of
    :mod:`cooptele.programs`, JAX's trace).
    """
    import os

    import jax

    if jax.config.jax_compilation_cache_dir:
        return jax.config.jax_compilation_cache_dir
    folder = os.environ.get("COOPTELE_CACHE_DIR")
    if folder is not None and folder.strip().lower() in ("off", "0", "none", ""):
        return None
    if folder is None:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        folder = os.path.join(base, "cooptele", "jax")
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError:
        return None  # an unwritable cache folder must not stop a flight
    jax.config.update("jax_compilation_cache_dir", folder)
    # bounded: the least recently used programs go first (JAX's LRU eviction, which needs
    # filelock, a dependency; without it JAX would refuse to compile, so it stays unbounded);
    # the lowerings in programs/ get a tenth of the bound (cooptele.programs)
    try:
        import filelock  # noqa: F401
    except ImportError:
        pass
    else:
        jax.config.update("jax_compilation_cache_max_size", cache_max_bytes())
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
        # every program, the small ones too: JAX keeps only those that took over 1 s to
        # compile, and the set-up's eager operations (one small program each) took 4.4 s of
        # a warm `cooptele mission` on the 2-core CPU (docs/performance.md, "Compile times")
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return folder


cache_dir = enable_compilation_cache()
