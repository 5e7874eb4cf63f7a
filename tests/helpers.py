"""Shared test builders (compiled functions cached per config)."""

import functools

import jax
import numpy as np

from cooptele.config import validate
from cooptele.sim import build, loop

FLY = jax.jit(loop.fly, static_argnames="record")
PAPER = "configs/paper.yaml"


@functools.lru_cache(maxsize=None)
def paper_cfg():
    from pathlib import Path

    from cooptele.config import load_config

    return load_config(Path(__file__).resolve().parents[1] / PAPER)


def paper_setup(duration=None, **overrides):
    cfg = paper_cfg()
    if overrides:
        raw = cfg.model_dump()
        cfg = validate(raw, overrides)
    return build.setup(cfg, duration)


def offsets_at_max(cfg, n_samples, seed=0):
    """(S, n, 2) contact offsets of exactly the configured maximum size, random directions."""
    r = cfg.contacts.offset_fraction * cfg.object.characteristic_size
    ang = np.random.default_rng(seed).uniform(0, 2 * np.pi, (n_samples, cfg.vehicles.count))
    return r * np.stack([np.cos(ang), np.sin(ang)], -1)
