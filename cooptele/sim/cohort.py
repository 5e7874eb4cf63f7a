"""A population of surrogate operators flown as one batch: cohorts and a segmented runner.

``draw_cohort`` draws N subjects, their contact offsets and noise keys from one seed;
``BatchRunner`` flies them (``jax.vmap`` of :func:`cooptele.sim.mission.fly_mission`'s
pieces) in time segments and stops early once every row has ended.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from cooptele.master import feedback as fb
from cooptele.master import operator as op
from cooptele.model.geometry import sample_offsets
from cooptele.sim.mission import (
    MissionMetrics,
    MissionParams,
    finalize,
    mission_advance,
    mission_axes,
    mission_start,
)
from cooptele.sim.plant import Sample
from cooptele.struct import pytree_dataclass

PLANT_STREAM = 1_000_033  # fold_in tag of the plant's random effects


@pytree_dataclass
class Cohort:
    """A population draw, one row per subject (leading axis N).

    Attributes:
      sample: Sample, contact offsets (N, n, 2) m, uniform in a disc of
        ``contacts.offset_fraction`` x the object size.
      subject: OperatorParams (N, ...).
      key: (N, 2) raw PRNG keys of the operators' noise (the sample's ``key``: the plant's).
    """

    sample: Sample
    subject: op.OperatorParams
    key: jax.Array


def draw_cohort(cfg, mp: MissionParams, n_subjects: int, seed: int, dtype=None) -> Cohort:
    """N subjects, their contact offsets and noise keys, all from ``seed``."""
    dtype = dtype or mp.object_radii.dtype
    pop = cfg.operator.to_params(mp.env)
    k_subj, k_off, k_noise = jax.random.split(jax.random.PRNGKey(seed), 3)
    subject = jax.vmap(op.sample_subject, in_axes=(None, 0))(pop, jax.random.split(k_subj, n_subjects))
    max_off = cfg.contacts.offset_fraction * cfg.object.characteristic_size
    off = jax.vmap(lambda k: sample_offsets(k, cfg.vehicles.count, max_off))(
        jax.random.split(k_off, n_subjects)
    )
    cast = lambda t: jax.tree.map(lambda x: x.astype(dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x, t)  # noqa: E731
    k_plant = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(seed), PLANT_STREAM), n_subjects)
    return Cohort(sample=Sample(offsets=off.astype(dtype), key=k_plant), subject=cast(subject),
                  key=jax.random.split(k_noise, n_subjects))  # fmt: skip


def take(tree, idx):
    return jax.tree.map(lambda x: x[idx], tree)


def concat(*trees):
    return jax.tree.map(lambda *xs: jnp.concatenate(xs), *trees)


def stack_feedback(fbps) -> fb.FeedbackParams:
    return jax.tree.map(lambda *xs: jnp.stack(xs), *fbps)


class BatchRunner:
    """jit(vmap) of start/advance/finalize for batches with per-row feedback params.

    ``run`` flies in time segments of ``segment`` control periods and stops early
    once every row has ended (completed, collided or diverged).
    """

    def __init__(self, setup, mp: MissionParams, segment: int = 500):
        self.s, self.mp, self.segment = setup, mp, segment
        axes = mission_axes(mp, feedback=True)
        self._start = jax.jit(jax.vmap(mission_start, in_axes=(None, None, axes, 0, 0, 0)))
        self._adv = jax.jit(jax.vmap(lambda ep, c, ks: mission_advance(ep, c, ks, record=False)[0],
                                     in_axes=(0, 0, None)))
        self._fin = jax.jit(jax.vmap(finalize, in_axes=(0, None, axes)))

    def run(self, cohort: Cohort, fbp: fb.FeedbackParams, progress=None) -> MissionMetrics:
        """``fbp``: FeedbackParams with a leading axis matching the cohort rows."""
        s, mp = self.s, self.mp
        mpb = mp.replace(feedback=fbp)
        ep, carry = self._start(s.model, s.params, mpb, cohort.sample, cohort.subject, cohort.key)
        for k0 in range(0, mp.periods if bool(jnp.any(carry.active)) else 0, self.segment):
            k1 = min(k0 + self.segment, mp.periods)
            carry = self._adv(ep, carry, jnp.arange(k0, k1))
            if progress is not None:
                progress(k1)
            if not bool(jnp.any(carry.active)):
                if progress is not None:
                    progress(mp.periods)
                break
        return self._fin(carry, s.params, mpb)
