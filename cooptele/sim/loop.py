"""The scripted flight: the episode of :mod:`cooptele.sim.episode` along a fixed reference.

``fly(model, params, sample, ref_p, ref_v)`` is written for one sample; batch it with
``jax.vmap`` over ``sample`` (and ``params`` to sweep gains). Physics every ``dt``
(1 ms), control and allocation every ``control_every`` steps (10 ms) with zero-order
hold, all inside one ``lax.scan``; the reference is one row (position, velocity) per
control step, orientation zero (the paper's).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from cooptele._engine import mjx
from cooptele.control.pose import PoseRef
from cooptele.model.params import FlightParams
from cooptele.sim import episode
from cooptele.sim import metrics as mx
from cooptele.sim.episode import SERIES_FIELDS, Carry, Episode, StepLog
from cooptele.sim.plant import Sample, true_grasp
from cooptele.struct import pytree_dataclass

__all__ = ["SERIES_FIELDS", "Carry", "Episode", "Sample", "ScriptedSource", "StepLog", "advance", "fly",
           "fly_downsampled", "start", "true_grasp"]


@pytree_dataclass
class ScriptedSource:
    """The reference source of a scripted path: ``xs`` = (p_d (3,), v_d (3,)) per control
    step, zero orientation; nothing happens between control steps."""

    def ready(self, state):
        return True

    def reference(self, state, xs):
        p_d, v_d = xs
        return PoseRef(p=p_d, v=v_d, R=jnp.eye(3, dtype=p_d.dtype), w=jnp.zeros(3, p_d.dtype))

    def tick(self, state, data, truth, tick, active):
        return state, active, None

    def end_period(self, before, after, keep, diverge, k):
        return after


def start(model: mjx.Model, params: FlightParams, sample: Sample):
    """(Episode, initial Carry) of one sample's scripted flight."""
    return episode.begin(model, params, sample, lambda grasp, data: (ScriptedSource(), None))


def advance(ep: Episode, carry: Carry, ks, ref_p, ref_v, record: bool = True):
    """Fly control steps ``ks`` (K,) along reference rows (K, 3): (Carry, StepLog or None)."""
    carry, logs = episode.advance(ep, carry, ks, (ref_p, ref_v), record)
    return carry, (logs[0] if record else None)


def fly(model: mjx.Model, params: FlightParams, sample: Sample, ref_p, ref_v, record: bool = True):
    """Fly one sample along a reference (K, 3) of positions and velocities, one per control step.

    Returns (Metrics, StepLog with a leading K axis, or None when ``record`` is False)."""
    ep, carry = start(model, params, sample)
    carry, logs = advance(ep, carry, jnp.arange(ref_p.shape[0]), ref_p, ref_v, record)
    return episode.metrics(carry, params), logs


def fly_downsampled(model: mjx.Model, params: FlightParams, sample: Sample, ref_p, ref_v, every: int,
                    fields: tuple[str, ...]):
    """``fly`` keeping only ``fields`` of the StepLog at every ``every``-th control step.

    Returns (Metrics, {field: (K // every, ...)}), rows at control steps 0, every, 2 every, ...
    Only one block of ``every`` steps is logged at a time (memory independent of the
    flight length); the metrics equal those of ``fly``.
    """
    ep, carry = start(model, params, sample)
    K = ref_p.shape[0]
    nb = K // every
    ks = jnp.arange(K)
    blocks = lambda a: a[: nb * every].reshape((nb, every) + a.shape[1:])  # noqa: E731

    def block(c, xs):
        c, log = advance(ep, c, *xs)
        return c, {f: getattr(log, f)[0] for f in fields}

    carry, series = jax.lax.scan(block, carry, (blocks(ks), blocks(ref_p), blocks(ref_v)))
    if nb * every < K:
        carry, _ = advance(ep, carry, ks[nb * every :], ref_p[nb * every :], ref_v[nb * every :], record=False)
    return episode.metrics(carry, params), series


def finalize(carry: Carry, params: FlightParams) -> mx.Metrics:
    """Metrics of a flight flown in segments (``start``, then ``advance`` calls)."""
    return episode.metrics(carry, params)
