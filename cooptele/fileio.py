"""Files written whole: a temporary file, fsync, then ``os.replace`` onto the final name.

A reader (or a run resumed after a kill) sees the previous file or the new one,
never a part. Light on purpose (standard library only): the experiment scripts
that run on the GPU image import it without the batch engine's dependencies.
"""

from __future__ import annotations

import json
import os
from pathlib import Path


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp.{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def save_figure(fig, path, **kwargs) -> None:
    """A matplotlib figure as a PNG written whole (``fig.savefig`` into memory, then atomic)."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", **kwargs)
    atomic_write_bytes(Path(path), buf.getvalue())


def write_json(path, obj, indent: int = 2, label: str = "") -> None:
    """A benchmark's or experiment's JSON report at ``path`` (folders made, written whole);
    prints ``wrote path`` (+ ``label``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(obj, indent=indent))
    print(f"wrote {path}{label}", flush=True)
