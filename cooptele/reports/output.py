"""What a one-flight command writes: trajectory, resolved config, metrics, figures."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import yaml

from cooptele.fileio import atomic_write_bytes, atomic_write_text
from cooptele.reports import figures as figs


def write_flight(out: Path, arrays: dict, cfg, metrics: dict, figures: bool = True) -> list[Path]:
    """trajectory.npz, config.yaml, metrics.json and (optionally) Figs. 6-8; returns the paths."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(out / "trajectory.npz", buf.getvalue())  # each file whole or not at all (a kill mid-way)
    atomic_write_text(out / "config.yaml", yaml.safe_dump(json.loads(cfg.model_dump_json()), sort_keys=False))
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2))
    written = [out / "trajectory.npz", out / "config.yaml", out / "metrics.json"]
    if figures:
        written += figs.write_all(arrays, cfg, out, metrics)
    return written
