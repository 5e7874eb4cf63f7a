"""Test set-up: float64 on the CPU, and one persistent compilation cache for the run.

The cache lives in the git-ignored ``.cache/jax`` of the checkout; the pytest workers and
every subprocess a test starts (they inherit ``COOPTELE_CACHE_DIR``) share it, so a program
that one of them compiled is loaded, not compiled again, by the others.
"""

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("COOPTELE_CACHE_DIR", str(ROOT / ".cache" / "jax"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
# XLA's backend at -O0: about half the compile time, the suite's largest cost; the
# arithmetic is the same IEEE arithmetic, only scheduled and vectorised less.
os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0").strip()

import jax  # noqa: E402

import cooptele  # noqa: E402,F401  (turns the cache on)

jax.config.update("jax_enable_x64", True)


# Files of one long compile and few tests go to the workers first: pytest-xdist hands out
# the files with the most tests first, which would leave these to the end, one
# worker flying them alone. None shares a compiled program with another file, so starting
# them together compiles nothing twice. The rest keep xdist's order (most tests first).
FIRST = ("test_tune_mission.py", "test_gradients.py", "test_tune.py")


def pytest_collection_modifyitems(config, items):
    count = {}
    for item in items:
        count[item.path] = count.get(item.path, 0) + 1
    first = {name: i for i, name in enumerate(FIRST)}
    items.sort(key=lambda item: (first.get(item.path.name, len(first)), -count[item.path], str(item.path)))
