"""Closed-form against constrained allocation in the loop.

Flies configs/paper.yaml (and a stressed variant) with 10 % contact offsets
for N samples per allocator and writes, side by side, the fraction of control
steps in which each constraint of (13) is violated on the applied force, and
the tracking error.

    .venv/bin/python -m experiments.compare_allocators --samples 64 --out runs/bench/allocators
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

from cooptele.allocation.constraints import NAMES  # noqa: E402
from cooptele.config import load_config, validate  # noqa: E402
from cooptele.model.geometry import sample_offsets  # noqa: E402
from cooptele.sim import build, loop  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = {
    "paper": {},
    # a moderately stressed variant: weaker suction cup, tighter joint cone, faster mission
    "moderate": {"contacts.adhesion.k_m": 60.0, "vehicles.cone_half_angle_deg": 20.0,
                 "reference.duration": 16.0, "flight.duration": 18.0},
    # a stressed variant: the joint cone tighter than the tilt the manoeuvre needs
    "stressed": {"contacts.adhesion.k_m": 60.0, "vehicles.cone_half_angle_deg": 12.0,
                 "reference.duration": 16.0, "flight.duration": 18.0},
}


def fly_all(cfg, offsets):
    s = build.setup(cfg)
    f = jax.jit(jax.vmap(lambda o: loop.fly(s.model, s.params, loop.Sample(offsets=o), s.ref_p, s.ref_v,
                                            record=False)[0]))
    t0 = time.perf_counter()
    m = jax.device_get(f(offsets))
    return m, time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=ROOT / "runs/bench/allocators")
    ap.add_argument("--scenarios", nargs="*", default=list(SCENARIOS), choices=list(SCENARIOS))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    base = load_config(ROOT / "configs/paper.yaml")
    r = base.contacts.offset_fraction * base.object.characteristic_size
    keys = jax.random.split(jax.random.key(args.seed), args.samples)
    offsets = jax.vmap(lambda k: sample_offsets(k, base.vehicles.count, r))(keys)
    rows, lines = {}, []
    scenarios = {k: SCENARIOS[k] for k in args.scenarios}
    for scen, over in scenarios.items():
        for solver in ("closed_form", "ipm"):
            cfg = validate(base.model_dump(), {**over, "allocation.solver": solver})
            m, wall = fly_all(cfg, offsets)
            viol = np.asarray(m.violation_fraction)  # (S, 8)
            rows[(scen, solver)] = dict(
                violation_fraction_mean={n: float(v) for n, v in zip(NAMES, viol.mean(0))},
                samples_with_violation={n: float(v) for n, v in zip(NAMES, (viol > 0).mean(0))},
                max_position_error_m=float(np.mean(m.max_position_error_m)),
                max_position_error_m_max=float(np.max(m.max_position_error_m)),
                tracking_performance_m=float(np.mean(m.tracking_performance_m)),
                max_attitude_error_deg=float(np.mean(m.max_attitude_error_deg)),
                allocation_not_converged_steps=float(np.mean(m.allocation_not_converged)),
                diverged=int(np.sum(m.diverged)), wall_s=wall)
    lines.append(f"Closed-form vs constrained (ipm) allocation in the loop, {args.samples} samples with contact "
                 f"offsets up to 10 % of the object size (seed {args.seed}).\n")
    lines.append("Command: `.venv/bin/python -m experiments.compare_allocators "
                 f"--samples {args.samples} --seed {args.seed} --scenarios {' '.join(args.scenarios)}`\n")
    for scen, over in scenarios.items():
        lines.append(f"\n### {scen} {json.dumps(over) if over else '(configs/paper.yaml as is)'}\n")
        lines.append("| quantity | closed_form | ipm |\n| --- | --- | --- |")
        a, b = rows[(scen, "closed_form")], rows[(scen, "ipm")]
        for n in NAMES:
            lines.append(f"| steps violating {n} (mean fraction) | {a['violation_fraction_mean'][n]:.4%} | "
                         f"{b['violation_fraction_mean'][n]:.4%} |")
        for k in ("tracking_performance_m", "max_position_error_m", "max_position_error_m_max",
                  "max_attitude_error_deg", "allocation_not_converged_steps", "diverged", "wall_s"):
            lines.append(f"| {k} | {a[k]:.4g} | {b[k]:.4g} |")
    (args.out / "allocators.md").write_text("\n".join(lines) + "\n")
    (args.out / "allocators.json").write_text(json.dumps({f"{k[0]}/{k[1]}": v for k, v in rows.items()}, indent=2))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
