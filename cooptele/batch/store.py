"""Results on disk: one Parquet file per chunk, written atomically, a manifest
that pins the sweep, and a merge into ``results.parquet`` at the end.

A chunk file exists under its final name only once completely written
(``os.replace`` of a temporary); a chunk that does not read back with the
expected sample indices is treated as missing and redone.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd

from cooptele.errors import ConfigError
from cooptele.fileio import atomic_write_text

MANIFEST = "sweep.json"


def chunk_path(out: Path, index: int, kind: str = "chunks") -> Path:
    """kind: "chunks" (one row per sample) or "timeseries" (one row per sample and kept step)."""
    return out / kind / f"chunk_{index:06d}.parquet"


def write_chunk(out: Path, index: int, frame: pd.DataFrame, kind: str = "chunks") -> None:
    path = chunk_path(out, index, kind)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.{os.getpid()}")
    frame.to_parquet(tmp, index=False)
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def chunk_state(out: Path, index: int, expect: np.ndarray, kind: str = "chunks") -> tuple[pd.DataFrame | None, str]:
    """(rows, "") of an intact chunk (its sample column == expect); (None, "") of one not written
    yet; (None, why) of one that is there but unreadable or holds other samples."""
    path = chunk_path(out, index, kind)
    if not path.is_file():
        return None, ""
    try:
        frame = pd.read_parquet(path)
    except Exception as e:  # noqa: BLE001 - any unreadable file is a corrupt chunk
        return None, f"unreadable ({type(e).__name__})"
    if "sample" not in frame or not np.array_equal(frame["sample"].to_numpy(), expect):
        return None, "holds other samples"
    return frame, ""


def read_chunk(out: Path, index: int, expect: np.ndarray, kind: str = "chunks") -> pd.DataFrame | None:
    """The chunk's rows if present and intact (sample column == expect), else None."""
    return chunk_state(out, index, expect, kind)[0]


def check_manifest(out: Path, manifest: dict, what: str = "sweep", name: str = MANIFEST) -> None:
    """Create the manifest ``out/name``, or refuse an output folder that holds a different
    ``what`` (a sweep, a tune run: the manifest's ``fingerprint`` decides)."""
    path = out / name
    if path.is_file():
        try:
            old = json.loads(path.read_text())
        except json.JSONDecodeError:
            old = {}
        if old.get("fingerprint") != manifest["fingerprint"]:
            raise ConfigError(
                f"--out {out}: this folder holds a different {what} ({old.get('name', '?')}, "
                f"fingerprint {old.get('fingerprint', '?')}); choose another folder or delete it"
            )
        return
    if out.exists() and any(p for p in out.iterdir() if not p.name.startswith(".")):
        raise ConfigError(f"--out {out}: folder is not empty and holds no {what}; choose another folder")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(manifest, indent=2))
