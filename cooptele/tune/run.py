"""The tuning loop: optax on the window objective, checkpointed and resumable.

A step: the training batch started at t = 0 with the current gains, flown without gradient
to the step's window (:mod:`cooptele.tune.windows`), the window's objective and its
gradient (reverse mode through MJX, the controllers and the allocator), one optimizer
update in theta (log gains), projected into the bounds. Every ``checkpoint_every`` steps
the optimizer state, theta and the history are written whole (:mod:`cooptele.fileio`); a
run killed at any point resumes from the last checkpoint with the same command and
continues bitwise as if it had not stopped (every number depends on the step alone).
"""

from __future__ import annotations

import io
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pandas as pd
import yaml

from cooptele.batch.store import check_manifest
from cooptele.config import validate
from cooptele.fileio import atomic_write_bytes, atomic_write_text
from cooptele.tune import blackbox, windows
from cooptele.tune import validate as val
from cooptele.tune.rollout import Problem

MANIFEST = "tune.json"
CHECKPOINT = "checkpoint.npz"

OPTIMIZERS = {"adam": optax.adam, "adamw": optax.adamw, "sgd": optax.sgd, "rmsprop": optax.rmsprop}
SCHEDULES = {
    "constant": lambda o: optax.constant_schedule(o.learning_rate),
    "cosine": lambda o: optax.cosine_decay_schedule(o.learning_rate, o.steps),
    "exponential": lambda o: optax.exponential_decay(o.learning_rate, o.steps, o.decay),
}


def optimizer(o) -> optax.GradientTransformation:
    """The optax chain of an optimizer spec: global-norm clipping (optional), then the method."""
    parts = [optax.clip_by_global_norm(o.clip_norm)] if o.clip_norm else []
    return optax.chain(*parts, OPTIMIZERS[o.name](SCHEDULES[o.schedule](o)))


# --------------------------------------------------------------------------- files


def _check_manifest(tune, out: Path) -> None:
    check_manifest(out, {"name": tune.spec.name, "fingerprint": tune.fingerprint()}, "tune run", MANIFEST)


def _save_checkpoint(out: Path, step: int, theta, opt_state, cost: dict) -> None:
    leaves = jax.tree.leaves(opt_state)
    buf = io.BytesIO()
    np.savez(buf, step=np.asarray(step), theta=np.asarray(theta), cost=np.asarray(json.dumps(cost)),
             **{f"opt{i}": np.asarray(x) for i, x in enumerate(leaves)})
    atomic_write_bytes(out / CHECKPOINT, buf.getvalue())


def _load_checkpoint(out: Path, opt_state0):
    path = out / CHECKPOINT
    if not path.is_file():
        return None
    with np.load(path) as z:
        leaves, treedef = jax.tree.flatten(opt_state0)
        restored = [jnp.asarray(z[f"opt{i}"], dtype=leaf.dtype) for i, leaf in enumerate(leaves)]
        return int(z["step"]), np.asarray(z["theta"]), jax.tree.unflatten(treedef, restored), json.loads(str(z["cost"]))


def _write_parquet(path: Path, frame: pd.DataFrame) -> None:
    buf = io.BytesIO()
    frame.to_parquet(buf, index=False)
    atomic_write_bytes(path, buf.getvalue())


def tuned_config(tune, values: dict) -> dict:
    """The base scenario (overrides applied) with the tuned values, as a plain mapping that
    ``load_config`` validates unchanged."""
    raw = json.loads(tune.base.model_dump_json())
    over = {k: v for k, v in values.items()}
    cfg = validate(raw, over)  # refuses (one line) anything the scenario would not take
    raw = json.loads(cfg.model_dump_json())
    raw["name"] = f"{tune.base.name}_tuned_{tune.spec.name}"
    return raw


# --------------------------------------------------------------------------- the run


class _Timer:
    def __init__(self):
        self.t0 = time.perf_counter()

    def __call__(self) -> float:
        return time.perf_counter() - self.t0


def _block(x):
    return jax.block_until_ready(x)


def measure_cost(problem: Problem, theta, draws, window: int, repeat: int = 3) -> dict:
    """The gradient's cost in forward windows, measured on this batch and window (compiled
    calls, the median of ``repeat`` timings each)."""
    ep, carry = problem.start(theta, draws)
    carry = problem.reach(theta, ep, carry, window)
    _block(problem.forward(theta, ep, carry, window))  # compiled
    _block(problem.grad(theta, ep, carry, window))
    tf, tg = [], []
    for _ in range(repeat):
        t = time.perf_counter()
        _block(problem.forward(theta, ep, carry, window))
        tf.append(time.perf_counter() - t)
        t = time.perf_counter()
        _block(problem.grad(theta, ep, carry, window))
        tg.append(time.perf_counter() - t)
    f, g = float(np.median(tf)), float(np.median(tg))
    return {"forward_s": f, "gradient_s": g, "gradient_in_forwards": g / f, "window": window}


def train_js(tune, step: int) -> np.ndarray:
    t = tune.spec.train
    return np.arange(t.samples) + (step * t.samples if t.resample else 0)


def run(tune, out: Path, *, progress=None, stop_after: int | None = None, devices=None, log=None) -> dict | None:
    """Run (or resume) a tune file into ``out``; returns the report (None when stopped early
    by ``stop_after`` steps, as a kill would)."""
    out = Path(out)
    _check_manifest(tune, out)
    spec = tune.spec
    problem = Problem(tune, devices)
    space = problem.space
    opt = optimizer(spec.optimizer)
    theta0 = space.theta0()
    opt_state = opt.init(jnp.asarray(theta0))
    theta, start, cost = theta0.copy(), 0, None
    ck = _load_checkpoint(out, opt_state)
    history = []
    if ck is not None:
        start, theta, opt_state, cost = ck
        if (out / "history.parquet").is_file():
            h = pd.read_parquet(out / "history.parquet")
            history = h[h["step"] < start].to_dict("records")
    vframes = pd.read_parquet(out / "validation.parquet") if (out / "validation.parquet").is_file() else None

    clock = _Timer()
    wall0 = history[-1]["wall_s"] if history else 0.0
    tr = spec.train
    radius = tune.offsets
    draws_fixed = None if tr.resample else problem.draws(tr.seed, train_js(tune, 0), radius["train"])
    draws_fixed = None if draws_fixed is None else problem.shard(draws_fixed, tr.samples)
    vs = spec.validation
    vjs = np.arange(vs.samples)
    vdraws = problem.draws(vs.seed, vjs, radius["validation"])

    def validation(label, step, th):
        nonlocal vframes
        if vframes is not None and ((vframes["label"] == label) & (vframes["step"] == step)).any():
            return
        res = problem.fly_validation(th, vdraws, vs.samples)
        f = val.frame(problem, label, step, vjs, res, vdraws)
        vframes = f if vframes is None else pd.concat([vframes[~((vframes["label"] == label) &
                                                                 (vframes["step"] == step))], f], ignore_index=True)
        _write_parquet(out / "validation.parquet", vframes)

    steps = spec.optimizer.steps
    if progress is not None:
        progress.start(total=steps, done=start)
    validation("initial", 0, theta0)
    if cost is None:
        d0 = draws_fixed if draws_fixed is not None else problem.shard(problem.draws(tr.seed, train_js(tune, 0),
                                                                                     radius["train"]), tr.samples)
        cost = measure_cost(problem, theta0, d0, 0)
        if spec.baseline is not None and spec.baseline.gradient_cost is not None:
            # the budget at the file's rate, the measured one kept beside it
            cost.update(measured_in_forwards=cost["gradient_in_forwards"],
                        gradient_in_forwards=float(spec.baseline.gradient_cost))
    evals = history[-1]["evals"] if history else 0.0
    labels = space.labels()
    for step in range(start, steps):
        draws = draws_fixed if draws_fixed is not None else problem.shard(
            problem.draws(tr.seed, train_js(tune, step), radius["train"]), tr.samples)
        w = windows.index(spec.horizon.placement, step, tune.n_windows, tr.seed)
        ep, carry = problem.start(theta, draws)
        carry = problem.reach(theta, ep, carry, w)
        (value, (means, _)), g = problem.grad(theta, ep, carry, w)
        g = np.asarray(g)
        updates, opt_state = opt.update(jnp.asarray(g), opt_state, jnp.asarray(theta))
        theta_new = space.project(np.asarray(theta) + np.asarray(updates))
        evals += w + cost["gradient_in_forwards"]
        row = {"step": step, "window": w, "t0_s": w * spec.horizon.window, "objective": float(value),
               "grad_norm": float(np.linalg.norm(g)), "evals": evals, "wall_s": wall0 + clock()}
        row.update({f"term.{n}": float(v) for n, v in means.items()})
        row.update({f"theta.{lab}": float(x) for lab, x in zip(labels, theta)})
        row.update({f"grad.{lab}": float(x) for lab, x in zip(labels, g)})
        phys = np.concatenate([np.ravel(x) for x in space.physical(np.asarray(theta), xp=np)])
        row.update({lab: float(x) for lab, x in zip(labels, phys)})
        history.append(row)
        theta = theta_new
        done = step + 1
        if done % spec.checkpoint_every == 0 or done == steps:
            _write_parquet(out / "history.parquet", pd.DataFrame(history))
            _save_checkpoint(out, done, theta, opt_state, cost)
        if vs.every and done % vs.every == 0 and done < steps:
            validation("step", done, theta)
        if progress is not None:
            progress.advance(row)
        if stop_after is not None and done >= stop_after and done < steps:
            return None
    validation("tuned", steps, theta)
    report = {"name": spec.name, "steps": steps, "cost": cost, "evals": evals,
              "wall_s": history[-1]["wall_s"] if history else 0.0, "compile_s": dict(problem.compile_s),
              "initial": space.values(theta0), "tuned": space.values(theta)}
    if spec.baseline is not None:
        report["baseline"] = _baselines(problem, tune, out, evals, radius, validation, log)
    vframes = pd.read_parquet(out / "validation.parquet")
    finals = {lab: vframes[vframes["label"] == lab] for lab in ("initial", "tuned", *report.get("baseline", {}))}
    report["validation"] = val.compare(finals, problem.mission)
    report["winner"] = min(finals, key=lambda lab: float(finals[lab]["score"].mean()))
    report["devices"] = [d.device_kind for d in problem.devices]
    atomic_write_text(out / "tuned.yaml", yaml.safe_dump(tuned_config(tune, space.values(theta)), sort_keys=False))
    atomic_write_text(out / "report.json", json.dumps(report, indent=2, default=float))
    from cooptele.tune.report import figure, markdown

    atomic_write_text(out / "report.md", markdown(report, tune))
    labels = iter(space.labels())
    columns = [[next(labels) for _ in range(e.size)] for e in space.entries]
    figure(pd.read_parquet(out / "history.parquet"), vframes, columns, out / "tuning.png")
    return report


def _baselines(problem, tune, out, budget, radius, validation, log) -> dict:
    """Each method at the gradient run's budget, on the training set's first draws; its
    answer validated like the tuned gains. Kept in baseline.json (a resumed run reuses it)."""
    path = out / "baseline.json"
    done = json.loads(path.read_text()) if path.is_file() else {}
    spec = tune.spec
    draws = problem.shard(problem.draws(spec.train.seed, train_js(tune, 0), radius["train"]), spec.train.samples)
    for name in spec.baseline.methods:
        if name not in done:
            t = time.perf_counter()
            res = blackbox.METHODS[name](problem, draws, budget, spec.baseline)
            done[name] = {"theta": [float(x) for x in res["theta"]], "evals": res["evals"],
                          "generations": res["generations"], "wall_s": time.perf_counter() - t,
                          "values": problem.space.values(res["theta"]), "trace": res["trace"]}
            atomic_write_text(path, json.dumps(done, indent=2))
        validation(name, spec.optimizer.steps, np.asarray(done[name]["theta"]))
    return done
