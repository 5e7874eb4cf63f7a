"""Test set-up: float64 on the CPU, one XLA thread pool per worker."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
