"""Fit the surrogate-operator population to the paper's feedback-off arm (Table I: t_f
27.82 (3.92) s, tracking 0.172 (0.038) m, 2/10 collisions) by the method of simulated
moments on the batch engine (:mod:`cooptele.batch.calibrate`): a coarse Sobol design over
the calibrated parameters, then a fine one in boxes around the coarse design's
``--refine-around`` best candidates (a multi-start: the distance is noisy and the paper's
ten subjects constrain some moments weakly, so its valleys are long and narrow), both
flown by the same subjects (common random numbers: the fine design's first ``--subjects``
draws are the coarse design's, so their distances differ by the candidates only). The
feedback-on arm is never flown here: it is predicted afterwards, with nothing refitted,
by ``cooptele study`` on the calibrated scenario.

Writes into ``--out``: ``design.csv`` (every candidate: design, parameters, moments,
distance), ``calibration.json`` (the target, the fit, the accepted set's ranges, the
command and wall times) and the calibrated scenario ``--scenario-out`` (the base scenario
with the fitted operator section), which ``mission``, ``study`` and ``sweep`` load.

Usage (GPU sizes; the CPU runs the same with small numbers):
  python -m experiments.calibrate_operators --config configs/mission.yaml --design 64 --subjects 96 \\
      --refine 32 --refine-subjects 192 --out runs/calibration --scenario-out configs/mission_calibrated.yaml
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pandas as pd
import yaml

from cooptele.batch import calibrate as cal
from cooptele.batch import run
from cooptele.config.load import ConfigError, parse_overrides, read_scenario, set_dotted
from cooptele.fileio import atomic_write_text


def fly_design(args, names, values, subjects, out: Path, seed: int) -> tuple[list[dict], float]:
    sw = cal.calibration_sweep(args.config, names, values, subjects, seed=seed, chunk=args.chunk, lanes=args.lanes,
                               time_limit=args.time_limit, overrides=parse_overrides(args.set))
    jax.config.update("jax_enable_x64", sw.base.precision == "float64")
    t0 = time.perf_counter()
    res = run(sw, out)
    return cal.point_moments(res), time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="configs/mission.yaml")
    ap.add_argument("--parameters", nargs="+", default=list(cal.PARAMETERS))
    ap.add_argument("--design", type=int, default=64, help="candidates of the coarse design (a power of 2)")
    ap.add_argument("--subjects", type=int, default=96, help="subjects per candidate of the coarse design")
    ap.add_argument("--refine", type=int, default=32, help="candidates of the fine design (0: none)")
    ap.add_argument("--refine-subjects", type=int, default=192)
    ap.add_argument("--refine-around", type=int, default=1, help="coarse candidates the fine design refines around")
    ap.add_argument("--time-limit", type=float, default=None, help="s (default: the scenario's flight.duration)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chunk", type=int, default=2048)
    ap.add_argument("--lanes", type=int, default=64)
    ap.add_argument("--set", action="append", default=[], help="KEY=VALUE scenario override, repeatable")
    ap.add_argument("--out", default="runs/calibration")
    ap.add_argument("--scenario-out", default=None, help="where the calibrated scenario goes (default: OUT/)")
    a = ap.parse_args(argv)
    names = cal.check_names(a.parameters)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    target = cal.Target.paper("off")
    rows, walls = [], {}

    def score(design, values, moments):
        for i, (v, m) in enumerate(zip(values, moments)):
            rows.append({"design": design, "candidate": i, **dict(zip(names, map(float, v))), **m,
                         "distance": cal.distance(m, target)})

    v1 = cal.design(names, a.design, a.seed)
    m1, walls["coarse s"] = fly_design(a, names, v1, a.subjects, out / "coarse", a.seed)
    score("coarse", v1, m1)
    if a.refine:
        starts = sorted(rows, key=lambda r: r["distance"])[:max(1, min(a.refine_around, a.refine))]
        per = np.diff(np.linspace(0, a.refine, len(starts) + 1).round().astype(int))
        v2 = np.concatenate([cal.design(names, int(n), a.seed + 1 + i,
                                        cal.refine_bounds(names, np.array([b[k] for k in names])))
                             for i, (b, n) in enumerate(zip(starts, per))])
        m2, walls["fine s"] = fly_design(a, names, v2, a.refine_subjects, out / "fine", a.seed)
        score("fine", v2, m2)
    df = pd.DataFrame(rows)
    atomic_write_text(out / "design.csv", df.to_csv(index=False))
    fit = df.loc[df["distance"].idxmin()]
    accepted = df[df["distance"] <= cal.accept_threshold()]
    fitted = cal.case(cal.scenario_section(a.config, parse_overrides(a.set)), names, [fit[k] for k in names])

    raw = read_scenario(Path(a.config))
    raw["name"] = f"{raw.get('name', 'mission')}_calibrated"
    for k, v in {**parse_overrides(a.set), **fitted}.items():
        set_dotted(raw, k, v)
    command = "python -m experiments.calibrate_operators " + " ".join(shlex.quote(x) for x in (argv or sys.argv[1:]))
    scen = Path(a.scenario_out) if a.scenario_out else out / "mission_calibrated.yaml"
    header = (f"# The mission with its operator population fitted to the paper's feedback-off arm (Table I)\n"
              f"# by the method of simulated moments (experiments/calibrate_operators.py):\n#   {command}\n"
              f"# Fitted: {', '.join(f'{k} = {fit[k]:.4g}' for k in names)} (distance {fit['distance']:.3g}).\n")
    atomic_write_text(scen, header + yaml.safe_dump(raw, sort_keys=False))
    report = {
        "command": command, "target": target.moments(), "target_se": target.standard_errors(),
        "parameters": {k: list(cal.PARAMETERS[k][1:]) for k in names},
        "fit": {k: float(fit[k]) for k in names},
        "fit_moments": {k: float(fit[k]) for k in cal.MOMENTS + ("subjects", "completed")},
        "fit_distance": float(fit["distance"]), "fit_design": str(fit["design"]),
        "accept_threshold": cal.accept_threshold(), "accepted": int(len(accepted)), "candidates": int(len(df)),
        "accepted_ranges": {k: [float(accepted[k].min()), float(accepted[k].max())] if len(accepted) else None
                            for k in names},
        "moment_ranges_over_design": {k: [float(df[k].min()), float(df[k].max())] for k in cal.MOMENTS},
        "wall": walls, "scenario": str(scen), "devices": [d.device_kind for d in jax.devices()],
        "jax": jax.__version__,
    }
    atomic_write_text(out / "calibration.json", json.dumps(report, indent=2))
    print(json.dumps({k: report[k] for k in ("fit", "fit_moments", "fit_distance", "accepted", "wall")}, indent=1))


if __name__ == "__main__":
    try:
        main()
    except ConfigError as e:  # a bad parameter name or override: its one line, no traceback
        sys.exit(f"error: {e}")
