"""Shared test builders.

Every scripted flight of the suite runs in segments of ``SEGMENT`` control steps through
ONE compiled ``loop.advance`` per team layout (and ``record`` flag), whatever its
duration: XLA compile time, not flying, is most of the suite's time. The segments fly
the same steps as ``loop.fly`` (tests/test_flight.py checks the two agree).
"""

import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from cooptele.config import load_config, validate
from cooptele.sim import build, loop
from cooptele.sim import metrics as mx

ROOT = Path(__file__).resolve().parents[1]
PAPER = "configs/paper.yaml"
SEGMENT = 100  # control steps per compiled call: 1 s at the paper's 100 Hz
# Tests of what is not the allocation (controllers, MJX, shapes, the batch engine, the CLI's
# plumbing) fly the closed form: the constrained allocator, the default, compiles into a
# larger program that they would only pay for. The allocation's own tests, the paper's
# flights (test_flight.py) and the gradients through the loop fly the default.
CLOSED_FORM = {"allocation.solver": "closed_form"}

_start = jax.jit(loop.start)
_advance = jax.jit(loop.advance, static_argnames="record")


@functools.lru_cache(maxsize=None)
def paper_cfg():
    return load_config(ROOT / PAPER)


def paper_setup(duration=None, **overrides):
    """``build.setup`` of configs/paper.yaml with dotted overrides; ``duration`` s a whole
    number of segments (the flight's own duration when None)."""
    cfg = paper_cfg()
    if overrides:
        cfg = validate(cfg.model_dump(), overrides)
    return build.setup(cfg, duration)


def _segments(s):
    if s.steps % SEGMENT:
        raise ValueError(f"flight of {s.steps} control steps: use a whole number of {SEGMENT}-step segments")
    return range(0, s.steps, SEGMENT)


def fly(s, sample, record=True, start=None):
    """(Metrics, StepLog or None) of ``loop.fly(s.model, s.params, sample, s.ref_p, s.ref_v)``.

    ``start``: (Episode, Carry) to fly from instead of ``loop.start``'s."""
    ep, carry = _start(s.model, s.params, sample) if start is None else start
    logs = []
    for k0 in _segments(s):
        sl = slice(k0, k0 + SEGMENT)
        carry, log = _advance(ep, carry, jnp.arange(k0, k0 + SEGMENT), s.ref_p[sl], s.ref_v[sl], record=record)
        logs.append(log)
    log = jax.tree.map(lambda *xs: np.concatenate(xs), *logs) if record else None
    return mx.finalize(carry.acc, s.t_control), log


def offsets_at_max(cfg, n_samples, seed=0):
    """(S, n, 2) contact offsets of exactly the configured maximum size, random directions."""
    r = cfg.contacts.offset_fraction * cfg.object.characteristic_size
    ang = np.random.default_rng(seed).uniform(0, 2 * np.pi, (n_samples, cfg.vehicles.count))
    return r * np.stack([np.cos(ang), np.sin(ang)], -1)


def check_tune_outputs(out: Path, tune):
    """What every tune run writes, checked: history, validation rows, figure, report, tuned YAML."""
    h = pd.read_parquet(out / "history.parquet")
    assert list(h["step"]) == list(range(tune.spec.optimizer.steps))
    for col in ("objective", "grad_norm", "wall_s", "evals", "window", "term.tracking", "term.violation"):
        assert col in h, col
    for path in tune.spec.parameters:  # each tuned parameter: its value, log-unit coordinate and gradient
        for col in (path, f"theta.{path}", f"grad.{path}"):
            assert any(c == col or c.startswith(col + "[") for c in h.columns), col
    assert np.all(np.isfinite(h["objective"])) and np.all(h["grad_norm"] > 0)
    v = pd.read_parquet(out / "validation.parquet")
    labels = {"initial", "tuned"} | set(tune.spec.baseline.methods if tune.spec.baseline else ())
    assert set(v["label"]) == labels
    for lab in labels:
        assert sorted(v.loc[v["label"] == lab, "sample"]) == list(range(tune.spec.validation.samples))
    for col in ("score", "violation_steps", "smooth.violation", "outcome", "failed"):
        assert col in v, col
    assert (out / "tuning.png").stat().st_size > 10_000
    assert "Winner on the validation set" in (out / "report.md").read_text()
    cfg = load_config(out / "tuned.yaml")  # the tuned scenario loads unchanged
    return h, v, cfg
