"""The tuner's compiled pieces: start a batch, fly one window (with or without gradient),
fly whole validation flights. One compile per shape, reused by every step.

Everything that differs between tune files of one shape (the model, the gains not tuned,
the reference, the objective's weights) is an argument of the compiled calls, not a
constant baked into them, so the persistent compilation cache serves every tune file of
that shape (the CI variants share their programs).

Batching: one sample's window is :func:`cooptele.sim.episode.advance` from the carry it
starts at; a batch is ``jax.vmap`` of it, its arrays sharded along the batch over every
local device (a ``Mesh`` as the batch engine's). Validation flights reuse the batch
engine's draws (:func:`cooptele.batch.engine.draw_offsets`, ``plant_key``,
``operator_draw``), so a validation set is the sweep of the same seed, sample for sample.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from cooptele import programs
from cooptele.batch.engine import draw_offsets, operator_draw, plant_key
from cooptele.sim import build, episode, loop
from cooptele.sim import metrics as mx
from cooptele.sim import mission as ms
from cooptele.sim.plant import Sample
from cooptele.struct import pytree_dataclass
from cooptele.tune import objective as obj
from cooptele.tune.space import Space

# Compiled programs of this process, by everything their trace depends on: a second tune
# run of the same shapes (a resumed run, another tune file) neither traces nor compiles
# again; in a new process, the lowering is read from cooptele.programs' store.
_EXECUTABLES: dict = {}


@pytree_dataclass
class World:
    """The compiled calls' shared arguments: nominal model, params (untuned gains at the
    scenario's values), mission params (or None), reference rows, objective weights (T,)."""

    model: object
    params: object
    mp: object
    ref_p: jax.Array
    ref_v: jax.Array
    weights: jax.Array


@pytree_dataclass
class Draws:
    """A sample set (leading axis B): contact offsets and plant key; mission: the operator."""

    sample: Sample
    subject: object
    noise: object


class Problem:
    """A tune file's batched rollouts. ``W`` control periods per window."""

    def __init__(self, tune, devices=None):
        self.tune = tune
        spec = tune.spec
        cfg = tune.base
        self.mission = spec.mode == "mission"
        self.setup = build.setup(cfg, tune.duration if not self.mission else None)
        self.dtype = self.setup.ref_p.dtype
        self.W = tune.window
        mp = ms.mission_params(cfg, spec.time_limit, self.dtype) if self.mission else None
        self.periods = mp.periods if self.mission else self.setup.steps
        self.pop = None
        if self.mission:
            cast = lambda t: jax.tree.map(lambda x: jnp.asarray(x, self.dtype) if jnp.issubdtype(jnp.asarray(x).dtype, jnp.floating) else jnp.asarray(x), t)
            self.pop = cast(cfg.operator.to_params(mp.env))
        self.space = Space(spec.parameters, self.setup.params, mp)
        self.world = World(model=self.setup.model, params=self.setup.params, mp=mp, ref_p=self.setup.ref_p,
                           ref_v=self.setup.ref_v, weights=obj.weight_vector(spec.objective.terms, self.dtype))
        self.devices = list(devices or jax.local_devices())
        self.mesh = Mesh(np.asarray(self.devices), ("batch",))
        self.agg = spec.objective.aggregate
        self._jit = {"start": jax.jit(self._start), "forward": jax.jit(self._forward),
                     "grad": jax.jit(jax.value_and_grad(self._loss, has_aux=True)),
                     "validate": jax.jit(self._validate_chunk)}
        self._compiled = {}
        self.compile_s = {}

    # -- draws --------------------------------------------------------------------------
    def draws(self, seed: int, js: np.ndarray, radius_fraction: float) -> Draws:
        """The batch engine's draws ``js`` of a sample set with ``seed`` (offsets as its only random axis)."""
        cfg = self.tune.base
        r = radius_fraction * cfg.object.characteristic_size
        n = cfg.vehicles.count
        js = jnp.asarray(js, jnp.int32)
        off = jax.vmap(lambda j: draw_offsets(seed, j, 0, n, r))(js).astype(self.dtype)
        key = jax.vmap(lambda j: plant_key(seed, j))(js)
        subject = noise = None
        if self.mission:
            subject, noise = jax.vmap(lambda j: operator_draw(seed, j, self.pop, self.dtype))(js)
        return Draws(sample=Sample(offsets=off, key=key), subject=subject, noise=noise)

    def shard(self, tree, n: int):
        """Put a batch (leading axis n) on the mesh, split along the batch where n allows."""
        k = len(self.devices)
        spec = PartitionSpec("batch") if n % k == 0 else PartitionSpec()
        return jax.device_put(tree, NamedSharding(self.mesh, spec))

    # -- one sample -----------------------------------------------------------------------
    def _start_one(self, params, mp, model, d: Draws):
        if self.mission:
            return ms.mission_start(model, params, mp, d.sample, d.subject, d.noise)
        return loop.start(model, params, d.sample)

    def _window_one(self, ep, carry, k0, world: World, params, mp):
        ep = ep.replace(params=params)
        if self.mission:
            ep = ep.replace(source=ep.source.replace(mp=mp))
        c0 = carry.replace(acc=mx.init(self.dtype))
        ks = k0 + jnp.arange(self.W)
        xs = None if self.mission else (jax.lax.dynamic_slice_in_dim(world.ref_p, k0, self.W),
                                        jax.lax.dynamic_slice_in_dim(world.ref_v, k0, self.W))
        c1, _ = episode.advance(ep, c0, ks, xs, record=False)
        z = jnp.zeros((), self.dtype)
        completion = distance = clearance = z
        unflown = 1.0 - c1.acc.steps.astype(self.dtype) / self.W
        if self.mission:
            unflown = unflown * (1.0 - c1.source.mis.completed.astype(self.dtype))
            a0, a1 = carry.source.mis, c1.source.mis
            t_w = self.W * params.control_every * params.dt
            completion = 1.0 - jax.nn.sigmoid((mp.env.completion_radius - a1.dist) / mp.completion_softness)
            distance = (a1.dist_int - a0.dist_int) / t_w
            clearance = a1.clearance_penalty - a0.clearance_penalty
        return c1, obj.WindowStats(smooth=mx.smooth(c1.acc), completion=completion, distance=distance,
                                   clearance=clearance, unflown=unflown)

    # -- batches (traced) -----------------------------------------------------------------
    def _start(self, theta, draws: Draws, world: World):
        params, mp = self.space.apply(theta, world.params, world.mp)
        return jax.vmap(self._start_one, in_axes=(None, None, None, 0))(params, mp, world.model, draws)

    def _objective(self, theta, ep, carry, k0, world):
        params, mp = self.space.apply(theta, world.params, world.mp)
        c1, stats = jax.vmap(self._window_one, in_axes=(0, 0, None, None, None, None))(ep, carry, k0, world, params, mp)
        j, values = obj.per_sample(stats, world.weights)
        return obj.aggregate(j, self.agg), c1, {n: jnp.mean(v) for n, v in values.items()}, j

    def _forward(self, theta, ep, carry, k0, world):
        return self._objective(theta, ep, carry, k0, world)

    def _loss(self, theta, ep, carry, k0, world):
        value, _, means, j = self._objective(theta, ep, carry, k0, world)
        return value, (means, j)

    # -- compiled calls -------------------------------------------------------------------
    def _static_key(self):
        """What the traced programs read from ``self`` (beyond their arguments' structure and shapes)."""
        s = self.tune.spec
        space = tuple((e.name, e.size, e.transform, tuple(e.scale) if e.transform == "linear" else None)
                      for e in self.space.entries)
        return (self.mission, self.W, self.periods, space, self.agg.kind, self.agg.level, self.agg.k,
                s.validation.lanes, tuple(d.id for d in self.devices))

    def _call(self, name, *args):
        return self.executable(name, *args)(*args)

    def executable(self, name, *args):
        """The compiled program ``name`` ("start", "forward", "grad", ...) for these
        arguments' shapes: compiled ahead of time on first use, timed in ``compile_s``."""
        fn = self._compiled.get(name)
        if fn is None:
            leaves, tree = jax.tree.flatten(args)
            key = (name, self._static_key(), tree,
                   tuple((x.shape, x.dtype, getattr(x, "sharding", None)) for x in map(jnp.asarray, leaves)))
            t0 = time.perf_counter()
            fn = _EXECUTABLES.get(key)
            if fn is None:  # its lowering kept across processes too (cooptele.programs)
                fn = _EXECUTABLES[key] = programs.compile(self._jit[name], args,
                                                          {"tune": name, "static": self._static_key()})
            self._compiled[name] = fn
            self.compile_s[name] = time.perf_counter() - t0
        return fn

    def start(self, theta, draws: Draws):
        """(Episode, Carry) batched, at t = 0 with the gains of ``theta``."""
        return self._call("start", jnp.asarray(theta, self.dtype), draws, self.world)

    def _window_args(self, theta, ep, carry, window: int):
        return jnp.asarray(theta, self.dtype), ep, carry, jnp.asarray(window * self.W, jnp.int32), self.world

    def compile_windows(self, theta, ep, carry) -> None:
        """Compile the forward and gradient windows for these shapes without running them."""
        for name in ("forward", "grad"):
            self.executable(name, *self._window_args(theta, ep, carry, 0))

    def forward(self, theta, ep, carry, window: int):
        """Window ``window`` without gradient: (J, carry at its end, {term: batch mean}, J per sample)."""
        return self._call("forward", *self._window_args(theta, ep, carry, window))

    def reach(self, theta, ep, carry, window: int):
        """The carry at the start of window ``window`` (windows before it flown, no gradient)."""
        for i in range(window):
            carry = self.forward(theta, ep, carry, i)[1]
        return carry

    def grad(self, theta, ep, carry, window: int):
        """((J, ({term: mean}, J per sample)), dJ/dtheta) of window ``window``."""
        return self._call("grad", *self._window_args(theta, ep, carry, window))

    # -- validation flights -----------------------------------------------------------------
    def _flight_one(self, params, mp, world, d: Draws):
        ep, carry = self._start_one(params, mp, world.model, d)
        if self.mission:
            carry, _ = ms.mission_advance(ep, carry, jnp.arange(self.periods), record=False)
            m = ms.finalize(carry, params, mp)
        else:
            carry, _ = loop.advance(ep, carry, jnp.arange(self.periods), world.ref_p, world.ref_v, record=False)
            m = loop.finalize(carry, params)
        return m, mx.smooth(carry.acc)

    def _validate_local(self, theta, draws, world):
        lanes = self.tune.spec.validation.lanes
        params, mp = self.space.apply(theta, world.params, world.mp)
        blocks = jax.tree.map(lambda x: x.reshape((-1, lanes) + x.shape[1:]), draws)
        one = jax.vmap(self._flight_one, in_axes=(None, None, None, 0))
        out = jax.lax.map(lambda d: one(params, mp, world, d), blocks)
        return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), out)

    def _validate_chunk(self, theta, draws, world):
        spec = PartitionSpec("batch")
        return jax.shard_map(self._validate_local, mesh=self.mesh, in_specs=(PartitionSpec(), spec, PartitionSpec()),
                             out_specs=spec, check_vma=False)(theta, draws, world)

    def validation_chunk(self) -> int:
        """Samples per validation call: a whole number of ``lanes``-wide vmaps on every device."""
        lanes = self.tune.spec.validation.lanes
        unit = lanes * len(self.devices)
        n = self.tune.spec.validation.samples
        return unit * max(1, min(8, -(-n // unit)))

    def fly_validation(self, theta, draws: Draws, n: int):
        """(metrics, smooth) of ``n`` full flights (draws padded to whole chunks)."""
        c = self.validation_chunk()
        outs = []
        shard = NamedSharding(self.mesh, PartitionSpec("batch"))
        th = jnp.asarray(theta, self.dtype)
        for i0 in range(0, n, c):
            idx = np.minimum(np.arange(i0, i0 + c), n - 1)
            part = jax.device_put(jax.tree.map(lambda x, i=idx: x[i], draws), shard)
            outs.append(jax.device_get(self._call("validate", th, part, self.world)))
        out = jax.tree.map(lambda *xs: np.concatenate(xs)[:n], *outs)
        return out
