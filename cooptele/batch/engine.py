"""The batch engine: one-sample flights, vmapped, in chunks, sharded over every
local device, stored per chunk, resumable and deterministic.

Sample ``g`` (0 <= g < points * samples) is grid point ``g // samples`` and
Monte Carlo draw ``j = g % samples``. Its random inputs come from
``fold_in(key(seed), j)`` alone, so every grid point sees the same contact
offsets for the same j (common random numbers) and nothing depends on the
chunk size, the device count or the process count.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import yaml
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from cooptele import programs
from cooptele.allocation.constraints import NAMES
from cooptele.batch import store
from cooptele.batch.spec import RANDOM_GAIN_PATHS, Disc, LogNormal, Normal, Sweep, Uniform
from cooptele.batch.summary import summarize
from cooptele.errors import ConfigError
from cooptele.master import operator as op
from cooptele.model.geometry import sample_offsets
from cooptele.sim import build, loop
from cooptele.sim.metrics import Outcome
from cooptele.sim import mission as ms

_OPERATOR_STREAM = 1_000_003  # fold_in tag of the operator's keys (random axes use 0, 1, ...)
_PLANT_STREAM = 1_000_033  # fold_in tag of the plant's random effects


def plant_key(seed: int, j):
    """The raw PRNG key of the plant's random effects of draw ``j`` of a sweep with ``seed``
    (every grid point's draw j shares it): re-fly a row with ``Sample(offsets, key)``."""
    key = jax.random.fold_in(jax.random.key(seed), j)
    return jax.random.key_data(jax.random.fold_in(key, _PLANT_STREAM))


def draw_offsets(seed: int, j, axis: int, n: int, radius):
    """Contact offsets (n, 2) of draw ``j`` of a sweep with ``seed`` whose random axis number
    ``axis`` (in sorted key order) is ``contacts.offsets``, uniform in a disc of ``radius`` m."""
    return sample_offsets(jax.random.fold_in(jax.random.fold_in(jax.random.key(seed), j), axis), n, radius)


def operator_draw(seed: int, j, pop, dtype):
    """(subject, raw noise key) of the surrogate operator of draw ``j`` of a mission sweep with
    ``seed``, from the population ``pop`` (every grid point's draw j shares them)."""
    k_op = jax.random.fold_in(jax.random.fold_in(jax.random.key(seed), j), _OPERATOR_STREAM)
    subject = op.sample_subject(pop, jax.random.key_data(jax.random.fold_in(k_op, 0)))
    subject = jax.tree.map(lambda x: x.astype(dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x, subject)
    return subject, jax.random.key_data(jax.random.fold_in(k_op, 1))


def _on_host(x):
    """A leaf NumPy can hold (everything but typed PRNG keys)."""
    dtype = getattr(x, "dtype", None)
    return dtype is None or not jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key)


def _stack(trees):
    """The grid points' trees stacked leaf by leaf, on the host: one transfer per leaf, no
    XLA program (an eager jnp.stack compiles one per leaf shape, seconds on a GPU)."""
    def stack(*xs):
        return jnp.asarray(np.stack([np.asarray(x) for x in xs])) if _on_host(xs[0]) else jnp.stack(xs)

    return jax.tree.map(stack, *trees)


def _varies(stacked):
    """in_axes tree: 0 for leaves that differ between grid points, None otherwise (compared
    on the host)."""
    def varies(x):
        if not _on_host(x):
            return 0 if not bool(jnp.all(x == x[:1])) else None
        h = np.asarray(x)
        return None if np.array_equal(h, np.broadcast_to(h[:1], h.shape), equal_nan=True) else 0

    return jax.tree.map(varies, stacked)


def _first(stacked):
    return jax.tree.map(lambda x: x[0], stacked)


def _pick(stacked, axes, point):
    """Grid point ``point``'s leaves: a leaf that differs between points gathered by the
    (per-sample) index, a shared one taken once, so it stays unbatched under vmap and the
    compiled loop computes what depends on it once per batch, not per sample."""
    return jax.tree.map(lambda x, a: x[0] if a is None else x[point], stacked, axes)


@dataclasses.dataclass
class Engine:
    sweep: Sweep
    devices: list

    def __post_init__(self):
        setups = [build.setup(cfg) for cfg in self.sweep.configs]
        self.setup0 = setups[0]
        self.n = self.setup0.params.n
        self.dtype = self.setup0.ref_p.dtype
        models = _stack([s.model for s in setups])
        self.model_axes = _varies(models)
        # leaves shared by every point are passed once; varying ones per sample
        self.model_shared = jax.tree.map(lambda x, a: x[0] if a is None else x, models, self.model_axes)
        self.params = _stack([s.params for s in setups])
        self.params_axes = _varies(self.params)
        self.ref_p = jnp.stack([s.ref_p for s in setups])
        self.ref_v = jnp.stack([s.ref_v for s in setups])
        # a sample's contact offsets: drawn when the sweep has random.contacts.offsets, else its
        # point's contacts.offsets (nominal when the config has none)
        self.base_offsets = jnp.stack([jnp.asarray(s.sample().offsets, self.dtype) for s in setups])
        self.offset_radius = jnp.asarray(
            [self._disc(c) * c.object.characteristic_size for c in self.sweep.configs], self.dtype)
        if self.sweep.spec.mode == "mission":
            mps = [ms.mission_params(c, self.sweep.spec.time_limit, self.dtype) for c in self.sweep.configs]
            self.mission = _stack(mps)
            cast = lambda t: jax.tree.map(lambda x: jnp.asarray(x, self.dtype) if jnp.issubdtype(jnp.asarray(x).dtype, jnp.floating) else jnp.asarray(x), t)  # noqa: E731
            self.population = _stack([cast(c.operator.to_params(mp.env)) for c, mp in zip(self.sweep.configs, mps)])
            self.mission_axes, self.population_axes = _varies(self.mission), _varies(self.population)
        self.mesh = Mesh(np.asarray(self.devices), ("batch",))
        self._fn = jax.jit(self._chunk)
        self._compiled = {}  # padded chunk length -> compiled call (memory checked once per shape)
        self.memory = {}
        # where a run's time goes (s): JAX's trace and lowering, XLA's compile (or its load from
        # the persistent cache), the device's run, the copy of the results to the host
        self.timing = {"lower_s": 0.0, "compile_s": 0.0, "run_s": 0.0, "fetch_s": 0.0}

    def program_key(self) -> dict:
        """What the compiled chunk closes over (the key of its lowering in
        :mod:`cooptele.programs`): every grid point's resolved scenario and the sweep's
        fields that reach the program (not the sample count, chunk, name or file: the
        samples' indices are its arguments), the devices it is sharded over."""
        spec = json.loads(self.sweep.spec.model_dump_json(exclude={"samples", "chunk", "name", "base"}))
        return {"engine": "sweep", "spec": spec, "devices": [str(d) for d in self.devices],
                "configs": [json.loads(c.model_dump_json()) for c in self.sweep.configs]}

    def _disc(self, cfg):
        d = self.sweep.spec.random.get("contacts.offsets")
        return d.disc if isinstance(d, Disc) else 0.0

    # -- one sample's inputs, all from (point, j) ---------------------------------
    def _draw(self, key, dist, shape):
        if isinstance(dist, Uniform):
            return jax.random.uniform(key, shape, self.dtype, *dist.uniform)
        if isinstance(dist, Normal):
            x = dist.normal[0] + dist.normal[1] * jax.random.normal(key, shape, self.dtype)
            return x if dist.clip is None else jnp.clip(x, *dist.clip)
        if isinstance(dist, LogNormal):
            return dist.lognormal[0] * jnp.exp(dist.lognormal[1] * jax.random.normal(key, shape, self.dtype))
        raise TypeError(dist)

    def _inputs(self, point, j):
        key = jax.random.fold_in(jax.random.key(self.sweep.spec.seed), j)
        params = _pick(self.params, self.params_axes, point)
        offsets = self.base_offsets[point]
        drawn = {}
        for a, (path, dist) in enumerate(sorted(self.sweep.spec.random.items())):
            k = jax.random.fold_in(key, a)
            if path == "contacts.offsets":
                offsets = draw_offsets(self.sweep.spec.seed, j, a, self.n, self.offset_radius[point])
                continue
            group, leaf = RANDOM_GAIN_PATHS[path]
            x = self._draw(k, dist, ())
            g = getattr(params, group)
            old = getattr(g, leaf)
            new = x if old.ndim == 0 else old * x  # a vector gain is scaled by the draw
            params = params.replace(**{group: g.replace(**{leaf: new.astype(old.dtype)})})
            drawn[path] = x
        return params, loop.Sample(offsets=offsets, key=plant_key(self.sweep.spec.seed, j)), drawn

    def _operator(self, point, j):
        """Mission mode: the point's mission, and the subject and operator noise of draw j."""
        mp = _pick(self.mission, self.mission_axes, point)
        pop = _pick(self.population, self.population_axes, point)
        subject, noise = operator_draw(self.sweep.spec.seed, j, pop, self.dtype)
        return mp, subject, noise

    def _one_mission(self, model, params, sample, drawn, point, j):
        """The teleoperated mission: subject and operator noise from (seed, j) alone."""
        mp, subject, noise = self._operator(point, j)
        metrics, _ = ms.fly_mission(model, params, mp, sample, subject, noise, record=False)
        drawn = {**drawn, "operator.route": subject.route, "operator.delay_s": subject.delay,
                 "operator.cruise_speed_mps": subject.cruise_speed, "operator.k_arm_N_per_m": subject.k_arm}
        return metrics, sample.offsets, drawn, {}

    def _one(self, model_part, point, j):
        model = jax.tree.map(lambda s, p, a: s if a is None else p, self.model_shared, model_part, self.model_axes)
        params, sample, drawn = self._inputs(point, j)
        if self.sweep.spec.mode == "mission":
            return self._one_mission(model, params, sample, drawn, point, j)
        ts = self.sweep.spec.timeseries
        if ts is None:
            metrics, _ = loop.fly(model, params, sample, self.ref_p[point], self.ref_v[point], record=False)
            series = {}
        else:
            metrics, series = loop.fly_downsampled(model, params, sample, self.ref_p[point], self.ref_v[point],
                                                   ts.every, tuple(ts.fields))
        return metrics, sample.offsets, drawn, series

    def replay(self, point: int, j: int):
        """Re-fly draw ``j`` of grid point ``point`` as the sweep flew it (the same inputs,
        from (seed, j) alone), recorded: (metrics, log). The log is a StepLog (mode
        reference) or a MissionLog (mode mission)."""
        model = jax.tree.map(lambda s, a: s if a is None else s[point], self.model_shared, self.model_axes)
        params, sample, _ = self._inputs(point, j)
        if self.sweep.spec.mode != "mission":
            return jax.jit(loop.fly)(model, params, sample, self.ref_p[point], self.ref_v[point])
        mp, subject, noise = self._operator(point, j)
        return jax.jit(ms.fly_mission)(model, params, mp, sample, subject, noise)

    def _lanes(self, point, j):
        """One compiled vmap of exactly ``lanes`` samples."""
        model_part = jax.tree.map(lambda s, a: None if a is None else s[point], self.model_shared, self.model_axes)
        axes = (jax.tree.map(lambda a: None if a is None else 0, self.model_axes,
                             is_leaf=lambda x: x is None), 0, 0)
        return jax.vmap(self._one, in_axes=axes)(model_part, point, j)

    def _local(self, point, j):
        """One device's shard (m * lanes,): a lax.map over fixed-width vmaps, so a
        sample's arithmetic never depends on the chunk size or the device count."""
        lanes = self.sweep.spec.lanes
        out = jax.lax.map(lambda pj: self._lanes(*pj), (point.reshape(-1, lanes), j.reshape(-1, lanes)))
        return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), out)

    def _chunk(self, point, j):
        spec = PartitionSpec("batch")
        return jax.shard_map(self._local, mesh=self.mesh, in_specs=(spec, spec), out_specs=spec,
                             check_vma=False)(point, j)

    def run_chunk(self, g: np.ndarray):
        """Metrics of global samples g (B,); padded (with copies of the last sample) so every
        device gets a whole number of ``lanes``-wide vmaps."""
        k = len(self.devices)
        unit = k * self.sweep.spec.lanes
        pad = (-len(g)) % unit
        gp = np.concatenate([g, np.repeat(g[-1:], pad)]) if pad else g
        s = self.sweep.spec.samples
        shard = NamedSharding(self.mesh, PartitionSpec("batch"))
        point = jax.device_put(jnp.asarray(gp // s, jnp.int32), shard)
        j = jax.device_put(jnp.asarray(gp % s, jnp.int32), shard)
        fn = self._compiled.get(len(gp))
        t = self.timing
        if fn is None:
            fn = self._compiled[len(gp)] = programs.compile(self._fn, (point, j), self.program_key(), t)
            self._check_memory(fn)
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(point, j))
        t1 = time.perf_counter()
        out = jax.device_get(out)
        t["run_s"] += t1 - t0
        t["fetch_s"] += time.perf_counter() - t1
        return jax.tree.map(lambda x: np.asarray(x)[: len(g)], out)

    def _check_memory(self, compiled):
        """Refuse (one line, before any compute) a ``lanes`` whose working set does not fit a
        device. lax.map runs one ``lanes``-wide vmap at a time, so ``lanes``, not the chunk,
        sets the memory; the chunk only adds its inputs and per-sample results."""
        mem = compiled.memory_analysis()
        if mem is None:
            return
        need = int(mem.temp_size_in_bytes + mem.argument_size_in_bytes + mem.output_size_in_bytes)
        limit = device_memory(self.devices[0])
        self.memory = {"xla_bytes_per_device_call": need, "device_bytes": limit,
                       "lanes": self.sweep.spec.lanes}
        if limit and need > 0.9 * limit:
            lanes = self.sweep.spec.lanes
            fit = max(1, int(lanes * 0.9 * limit / need))
            raise ConfigError(f"lanes: {lanes} samples per vmap need {need / 2**30:.1f} GiB on "
                              f"{self.devices[0].device_kind}, more than 90 % of its {limit / 2**30:.1f} GiB; "
                              f"use lanes <= {fit}")


def series_frame(sweep: Sweep, g: np.ndarray, series: dict, t_control: float) -> pd.DataFrame:
    """Long format: one row per (sample, kept control step); vector fields flattened
    into columns ``name[i]`` / ``name[i,j]``."""
    every = sweep.spec.timeseries.every
    nb = next(iter(series.values())).shape[1]
    cols = {"sample": np.repeat(g, nb), "step": np.tile(np.arange(nb) * every, len(g))}
    cols["t_s"] = cols["step"] * t_control
    for name in sweep.spec.timeseries.fields:
        v = np.asarray(series[name])
        flat = v.reshape(len(g) * nb, -1)
        if v.ndim == 2:
            cols[name] = flat[:, 0]
            continue
        for c, idx in enumerate(np.ndindex(*v.shape[2:])):
            cols[f"{name}[{','.join(map(str, idx))}]"] = flat[:, c]
    return pd.DataFrame(cols)


def device_memory(device) -> int | None:
    """Bytes a device can hold: the allocator's limit (GPU), else the host's RAM (CPU)."""
    try:
        stats = device.memory_stats() or {}
    except Exception:  # noqa: BLE001 - backends without memory stats
        stats = {}
    if stats.get("bytes_limit"):
        return int(stats["bytes_limit"])
    if device.platform == "cpu":
        import os

        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    return None


def frame(sweep: Sweep, g: np.ndarray, out) -> pd.DataFrame:
    """One row per sample: its parameters, metrics and status flags."""
    metrics, offsets, drawn = out[:3]
    s = sweep.spec.samples
    cols = {"sample": g, "point": g // s, "draw": g % s}
    for axis in sweep.axes:
        vals = [sweep.points[p][axis] for p in g // s]
        cols[f"grid.{axis}"] = [json.dumps(v) if not isinstance(v, (int, float)) else float(v) for v in vals]
    for i in range(offsets.shape[1]):
        cols[f"offset{i}_t_m"] = offsets[:, i, 0]
        cols[f"offset{i}_z_m"] = offsets[:, i, 1]
    for path, x in drawn.items():
        if path == "operator.route":  # the subject's drawn route, by name (master/operator.py)
            cols[path] = [("over", "left", "right")[int(r)] for r in np.asarray(x)]
        else:
            cols[path if path.startswith("operator.") else f"random.{path}"] = x
    _metric_columns(cols, metrics, "")
    cols["outcome"] = [Outcome(int(o)).name for o in np.asarray(metrics.outcome)]  # the verdict, by name
    if sweep.spec.mode == "mission":
        # collided, diverged, out of the allocator's reach or not there in time; an invalid start is no failure
        cols["failed"] = ~np.asarray(metrics.completed) & ~np.asarray(metrics.invalid_start)
    else:
        cols["failed"] = np.asarray(metrics.outcome) != Outcome.COMPLETED
    return pd.DataFrame(cols)


def _metric_columns(cols: dict, metrics, prefix: str) -> None:
    """Flatten a metrics pytree: nested dataclasses as ``prefix.``, (8,) margins by
    constraint name, (3,) points as ``_x _y _z``."""
    for name, v in metrics.__dict__.items():
        if dataclasses.is_dataclass(v):
            _metric_columns(cols, v, f"{prefix}{name}.")
            continue
        v = np.asarray(v)
        if v.ndim == 2 and v.shape[1] == len(NAMES):
            for c, nm in enumerate(NAMES):
                cols[f"{prefix}{name}.{nm}"] = v[:, c]
        elif v.ndim == 2 and v.shape[1] == 3:
            for c, ax in enumerate("xyz"):
                cols[f"{prefix}{name}_{ax}"] = v[:, c]
        else:
            cols[f"{prefix}{name}"] = v


def chunks(sweep: Sweep, chunk: int):
    """[(chunk index, global sample indices)], fixed by the chunk size."""
    total = sweep.total
    return [(i, np.arange(i * chunk, min((i + 1) * chunk, total))) for i in range(math.ceil(total / chunk))]


def versions() -> dict:
    import mujoco

    import cooptele

    out = {"cooptele": cooptele.__version__, "jax": jax.__version__, "mujoco": mujoco.__version__,
           "numpy": np.__version__, "pandas": pd.__version__}
    try:
        from importlib.metadata import version

        out["jaxlib"] = version("jaxlib")
        out["mujoco-mjx"] = version("mujoco-mjx")
    except Exception:  # noqa: BLE001
        pass
    out["devices"] = [d.device_kind for d in jax.devices()]
    return out


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run(sweep: Sweep, out: Path, *, process_index: int = 0, process_count: int = 1,
        progress=None, devices=None, merge_timeout: float = 86400.0, log=None) -> pd.DataFrame | None:
    """Run (or resume) a sweep into ``out``; returns the merged results on the merging process.

    ``log``: where one-line notes go (a chunk found corrupt and recomputed); default stderr."""
    out = Path(out)
    manifest = {"name": sweep.spec.name, "fingerprint": sweep.fingerprint(), "total_samples": sweep.total,
                "grid_points": sweep.n_points, "samples_per_point": sweep.spec.samples}
    store.check_manifest(out, manifest)
    chunk = sweep.spec.chunk
    todo = [(i, g) for i, g in chunks(sweep, chunk) if i % process_count == process_index]
    missing = []
    for i, g in todo:
        done_i, why = _chunk_state(sweep, out, i, g)
        if not done_i:
            missing.append((i, g))
            if why:  # a repair is reported, never silent
                (log or _stderr)(f"{store.chunk_path(out, i).relative_to(out)}: {why}; recomputed")
    engine = None
    done = sum(len(g) for _, g in todo) - sum(len(g) for _, g in missing)
    if progress is not None:
        progress.start(total=sum(len(g) for _, g in todo), done=done)
    setup_s = write_s = 0.0
    for i, g in missing:
        if engine is None:
            t0 = time.perf_counter()
            engine = Engine(sweep, devices or jax.local_devices())
            setup_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = engine.run_chunk(g)
        t1 = time.perf_counter()
        if sweep.spec.timeseries is not None:  # written first: the results chunk marks the chunk done
            store.write_chunk(out, i, series_frame(sweep, g, res[3], engine.setup0.t_control), "timeseries")
        store.write_chunk(out, i, frame(sweep, g, res))
        write_s += time.perf_counter() - t1
        if progress is not None:
            progress.advance(len(g), time.perf_counter() - t0)
    if engine is not None:
        if engine.memory:
            store.atomic_write_text(out / "memory.json", json.dumps(engine.memory, indent=2))
        timing = {"setup_s": setup_s, **engine.timing, "write_s": write_s,
                  "samples": sum(len(g) for _, g in missing), "process": process_index}
        name = "timing.json" if process_count == 1 else f"timing_{process_index}.json"
        store.atomic_write_text(out / name, json.dumps(timing, indent=2))
        if progress is not None and hasattr(progress, "timing"):
            progress.timing(timing)
    if process_index != 0:
        return None
    res = merge(sweep, out)
    waited = 0.0
    while res is None and process_count > 1 and waited < merge_timeout:
        time.sleep(1.0)  # the other processes are still writing their chunks
        waited += 1.0
        res = merge(sweep, out)
    return res


def _n_kept(sweep: Sweep) -> int:
    cfg = sweep.base
    return build.control_steps(cfg) // sweep.spec.timeseries.every


def _chunk_state(sweep: Sweep, out: Path, i: int, g: np.ndarray) -> tuple[bool, str]:
    """(done, why not: "" for a chunk not written yet)."""
    rows, why = store.chunk_state(out, i, g)
    if rows is None:
        return False, why
    ts = sweep.spec.timeseries
    if ts is None:
        return True, ""
    series, why = store.chunk_state(out, i, np.repeat(g, _n_kept(sweep)), "timeseries")
    if series is not None:
        return True, ""
    return False, f"its time series {why}" if why else "its time series is missing"


def merge(sweep: Sweep, out: Path) -> pd.DataFrame | None:
    """Concatenate all chunks (if all present) into results.parquet + summary."""
    parts, series = [], []
    for i, g in chunks(sweep, sweep.spec.chunk):
        if not _chunk_state(sweep, out, i, g)[0]:
            return None
        parts.append(store.read_chunk(out, i, g))
        if sweep.spec.timeseries is not None:
            series.append(store.read_chunk(out, i, np.repeat(g, _n_kept(sweep)), "timeseries"))
    res = pd.concat(parts, ignore_index=True)
    if series:
        tmp = out / ".timeseries.parquet.tmp"
        pd.concat(series, ignore_index=True).to_parquet(tmp, index=False)
        tmp.replace(out / "timeseries.parquet")
    tmp = out / ".results.parquet.tmp"
    res.to_parquet(tmp, index=False)
    tmp.replace(out / "results.parquet")
    summ = summarize(sweep, res)
    store.atomic_write_text(out / "summary.csv", summ.to_csv(index=False))
    store.atomic_write_text(out / "summary.json", summ.to_json(orient="records", indent=2))
    store.atomic_write_text(out / "versions.json", json.dumps(versions(), indent=2))
    store.atomic_write_text(out / "base_config.yaml",
                            yaml.safe_dump(json.loads(sweep.base.model_dump_json()), sort_keys=False))
    store.atomic_write_text(out / "sweep.yaml", yaml.safe_dump(json.loads(sweep.spec.model_dump_json()), sort_keys=False))
    return res
