"""What a one-flight command writes: trajectory, resolved config, metrics, figures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from cooptele.reports import figures as figs


def write_flight(out: Path, arrays: dict, cfg, metrics: dict, figures: bool = True) -> list[Path]:
    """trajectory.npz, config.yaml, metrics.json and (optionally) Figs. 6-8; returns the paths."""
    np.savez_compressed(out / "trajectory.npz", **arrays)
    (out / "config.yaml").write_text(yaml.safe_dump(json.loads(cfg.model_dump_json()), sort_keys=False))
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    written = [out / "trajectory.npz", out / "config.yaml", out / "metrics.json"]
    if figures:
        written += figs.write_all(arrays, cfg, out)
    return written
