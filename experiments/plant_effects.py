"""What the plant's effects do to the scripted mission: an ablation, scenarios, gains, epsilon.

Flies configs/paper.yaml's scripted detour (32 s) for N samples of 10 % contact offsets
(the same draws in every row: common random numbers) and writes, per row, the mean
(and 5-95 % range) of the tracking performance (1/t_f) int |x~| dt, the max position and
attitude errors and the worst joint-cone margin:

* **ablation**: the ideal team, each effect alone, every effect, every effect but one;
* **scenarios**: heavier load, lighter or more vehicles, slower rotors, lower gains,
  15 % offsets, all with every effect on, beside the ideal team;
* **epsilon**: epsilon of (15) on a scenario where the constraints are active, with the
  allocation's side: the RMS step-to-step change of the allocated forces, the joint
  cones' worst margin and the steps violating (13).

A run of some ``--parts`` replaces those parts of an existing ``plant_effects.json`` in
``--out`` and keeps the others; the markdown is written from the whole file.

Rows that differ only in traced parameters share one compiled program (a vmap over
rows x samples); a vehicle count is one more program.

    .venv/bin/python -m experiments.plant_effects --samples 16 --out docs/results/plant
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from cooptele.config import load_config, validate  # noqa: E402
from cooptele.config.plant_schema import IDEAL  # noqa: E402
from cooptele.model.geometry import sample_offsets  # noqa: E402
from cooptele.sim import build, episode, loop  # noqa: E402
from cooptele.sim import metrics as mx  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EFFECTS = {"actuators": "plant.actuators.enabled", "sensing": "plant.sensing.enabled",
           "mismatch": "plant.mismatch.enabled", "joints": "plant.joints.enabled"}
ALL_ON = {v: True for v in EFFECTS.values()}
ALL_OFF = {v: False for v in EFFECTS.values()}

ABLATION = {"ideal team": ALL_OFF}
ABLATION.update({f"{k} only": {**ALL_OFF, v: True} for k, v in EFFECTS.items()})
ABLATION["every effect"] = ALL_ON
ABLATION.update({f"all but {k}": {**ALL_ON, v: False} for k, v in EFFECTS.items()})

SCENARIOS = {  # rows of the scenario table: (label, vehicle count, overrides)
    "paper (3 vehicles, 2.4 kg)": (3, {}),
    "4 kg object": (3, {"object.mass": 4.0}),
    "rotor lag 60 ms": (3, {"plant.actuators.time_constant": 0.06}),
    "K_P / 4, K_D / 2": (3, {"gains.kp": [2.25, 2.25, 2.25, 6.25, 6.25, 6.25], "gains.kd": [3.0, 3.0, 3.0, 5.0, 5.0, 5.0]}),
    "15 % offsets": (3, {"contacts.offset_fraction": 0.15}),
    "onboard pose estimate": (3, {"plant.sensing.source": "onboard"}),
    "4 vehicles": (4, {"vehicles.count": 4}),
    "6 vehicles": (6, {"vehicles.count": 6, "contacts.tool_length": 0.35}),
}

STRESSED = {"object.mass": 4.0}  # the 4 kg object, with the joint cones of EPS_CONES
EPS_CONES = (10.0, 15.0)  # deg: the cones exceeded most of the flight / active at times
EPSILONS = (0.01, 0.2, 1.0, 5.0, 25.0)


def _cfg(base, over):
    return validate(base.model_dump(), {"contacts.offsets": None, **over})


def fly_rows(base, rows: dict, samples: int, seed: int):
    """{label: metrics dict of arrays (samples,)} for rows {label: overrides} sharing statics."""
    cfgs = {k: _cfg(base, o) for k, o in rows.items()}
    setups = {k: build.setup(c) for k, c in cfgs.items()}
    s0 = next(iter(setups.values()))
    keys = jax.random.split(jax.random.PRNGKey(seed), samples)
    params, offs, pkeys = [], [], []
    for k, s in setups.items():
        r = cfgs[k].contacts.offset_fraction * cfgs[k].object.characteristic_size
        offs.append(jax.vmap(lambda kk: sample_offsets(jax.random.fold_in(kk, 0), s.params.n, r))(keys))
        pkeys.append(jax.vmap(lambda kk: jax.random.key_data(jax.random.fold_in(kk, 1)))(keys))
        params.append(s.params)
    stack = lambda xs: jax.tree.map(lambda *a: jnp.stack(a), *xs)  # noqa: E731
    P = stack(params)
    off = jnp.stack(offs)  # (R, S, n, 2)
    pk = jnp.stack(pkeys)

    def one(p, o, k):
        ep, carry = loop.start(s0.model, p, loop.Sample(offsets=o, key=k))
        carry, _ = loop.advance(ep, carry, jnp.arange(s0.ref_p.shape[0]), s0.ref_p, s0.ref_v, False)
        return episode.metrics(carry, p), mx.smooth(carry.acc).force_rate_N2

    f = jax.jit(jax.vmap(jax.vmap(one, in_axes=(None, 0, 0)), in_axes=(0, 0, 0)))
    t0 = time.perf_counter()
    out, rate = jax.device_get(f(P, off, pk))
    wall = time.perf_counter() - t0
    res = {}
    for i, k in enumerate(rows):
        m = jax.tree.map(lambda x: np.asarray(x)[i], out)
        res[k] = {"tracking_performance_m": m.tracking_performance_m, "max_position_error_m": m.max_position_error_m,
                  "max_attitude_error_deg": m.max_attitude_error_deg,
                  "worst_cone_margin_N": m.worst_margin[:, 0], "diverged": m.diverged,
                  "max_rotor_thrust_N": m.max_rotor_thrust_N,
                  "violation_fraction_any": m.violation_fraction.max(-1),
                  "force_rate_rms_N": np.sqrt(np.asarray(rate)[i])}
    return res, wall


def _stats(x):
    x = np.asarray(x, float)
    return {"mean": float(x.mean()), "q05": float(np.quantile(x, 0.05)), "q95": float(np.quantile(x, 0.95))}


def summarize(res):
    return {k: {m: _stats(v) for m, v in r.items()} for k, r in res.items()}


def table(summary, title, cols=("tracking_performance_m", "max_position_error_m", "max_attitude_error_deg",
                               "max_rotor_thrust_N", "diverged")):
    head = {"tracking_performance_m": "tracking (1/t_f) ∫‖x̃‖dt, m", "max_position_error_m": "max ‖x̃‖, m",
            "max_attitude_error_deg": "max attitude error, deg", "violation_fraction_any": "steps violating (13)",
            "diverged": "diverged", "max_rotor_thrust_N": "max rotor thrust, N (limit 7)",
            "force_rate_rms_N": "RMS change of f per step, N", "worst_cone_margin_N": "worst cone margin, N"}
    lines = [f"### {title}", "", "| | " + " | ".join(head[c] for c in cols) + " |",
             "| --- |" + " --- |" * len(cols)]
    for k, r in summary.items():
        cells = [f"{r[c]['mean']:.0%}" if c in ("diverged", "violation_fraction_any") else
                 f"{r[c]['mean']:.4g} [{r[c]['q05']:.3g}, {r[c]['q95']:.3g}]" for c in cols]
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("runs/plant_effects"))
    ap.add_argument("--parts", default="ablation,scenarios,epsilon")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    base = load_config(ROOT / "configs" / "paper.yaml")
    parts = a.parts.split(",")
    path = a.out / "plant_effects.json"
    report = json.loads(path.read_text()) if path.is_file() else {}
    if report and (report.get("samples"), report.get("seed")) != (a.samples, a.seed):
        report = {}  # another draw: the kept parts would not share these samples
    report.update({"samples": a.samples, "seed": a.seed, "config": "configs/paper.yaml",
                   "solver": base.allocation.solver, "jax": jax.__version__, "device": jax.devices()[0].device_kind})
    if "ablation" in parts:
        res, wall = fly_rows(base, ABLATION, a.samples, a.seed)
        report["ablation"] = summarize(res)
        report["ablation_wall_s"] = wall
    if "scenarios" in parts:
        groups = {}
        for label, (n, over) in SCENARIOS.items():
            groups.setdefault(n, {})[label] = over
            groups.setdefault(n, {})[label + " (ideal team)"] = {**over, **IDEAL}
        summ = {}
        for n, rows in groups.items():
            res, _ = fly_rows(base, rows, a.samples, a.seed)
            summ.update(summarize(res))
        order = [k for label in SCENARIOS for k in (label, label + " (ideal team)")]
        report["scenarios"] = {k: summ[k] for k in order}
    if "epsilon" in parts:
        rows = {f"{c:g} deg cone, epsilon {e:g}": {**STRESSED, "vehicles.cone_half_angle_deg": c, "gains.epsilon": e}
                for c in EPS_CONES for e in EPSILONS}
        res, _ = fly_rows(base, rows, a.samples, a.seed)
        report["epsilon"] = summarize(res)
        report["epsilon_scenario"] = STRESSED
    md = [f"Scripted detour of configs/paper.yaml, {a.samples} draws of 10 % contact offsets (the same in "
          f"every row), allocation `{report['solver']}`; mean [5 %, 95 %] over the draws.\n"]
    if "ablation" in report:
        md.append(table(report["ablation"], "Ablation: which effect makes the error"))
    if "scenarios" in report:
        md.append(table(report["scenarios"], "Scenarios, every effect on beside the ideal team"))
    if "epsilon" in report:
        md.append(table(report["epsilon"], f"epsilon on constrained scenarios ({report['epsilon_scenario']}, joint cones of {EPS_CONES} deg)",
                        cols=("tracking_performance_m", "force_rate_rms_N", "worst_cone_margin_N",
                              "max_rotor_thrust_N", "violation_fraction_any", "diverged")))
    path.write_text(json.dumps(report, indent=1))
    (a.out / "plant_effects.md").write_text("\n".join(md))
    print("\n".join(md))


if __name__ == "__main__":
    main()
