"""``cooptele render RUN_DIR``: a flown run as an MP4 (or GIF) from its recorded trajectory,
drawn offscreen by MuJoCo (EGL: headless, on the CPU through Mesa or on a GPU).

A fly or mission folder is rendered from its ``trajectory.npz``; a sweep or study folder
has none, so its sample ``--sample`` (default: the largest position error) is re-flown first,
recorded, into ``RUN_DIR/replay/`` (``cooptele.refly``).
"""

from __future__ import annotations

import time
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer

from cooptele.cli.common import err, fail
from cooptele.errors import ConfigError


class Camera(str, Enum):
    follow = "follow"  # follows the object
    fig5 = "fig5"  # the operator's fixed camera of the scenario (environment.camera), as the paper's Fig. 5


def render(
    run_dir: Annotated[Path, typer.Argument(help="a run folder of fly or mission (or of a sweep or study: a sample is re-flown)")],
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="video file, .mp4 or .gif (default RUN_DIR/flight.mp4)")] = None,
    gif: Annotated[bool, typer.Option("--gif", help="write a GIF (RUN_DIR/flight.gif) instead of an MP4")] = False,
    camera: Annotated[Camera, typer.Option(help="camera")] = Camera.follow,
    width: Annotated[int, typer.Option(min=16, max=4096, help="pixels (even)")] = 640,
    height: Annotated[int, typer.Option(min=16, max=4096, help="pixels (even)")] = 480,
    fps: Annotated[float, typer.Option(min=1, max=120, help="frames per second of flight time")] = 25.0,
    seconds: Annotated[Optional[float], typer.Option(min=0.01, help="render only the first SECONDS s")] = None,
    sample: Annotated[Optional[int], typer.Option(min=0, help="sweep/study: the sample to re-fly (default: largest max position error)")] = None,
) -> None:
    """Render a flown run to a video (MP4, or GIF with --gif)."""
    from cooptele.reports import render as rd
    from cooptele.reports.runs import load_run, refly, run_kind

    if width % 2 or height % 2:
        raise fail(ConfigError(f"--width {width} --height {height}: must be even (H.264 halves the colour planes)"))
    if out is None:
        out = Path(run_dir) / ("flight.gif" if gif else "flight.mp4")
    if out.suffix not in (".mp4", ".gif"):
        raise fail(ConfigError(f"--out {out}: the suffix must be .mp4 or .gif"))
    if not out.parent.is_dir():
        raise fail(ConfigError(f"--out {out}: no such folder {out.parent}"))
    try:
        run_kind(run_dir)
    except ConfigError as e:
        raise fail(e) from None
    problem = rd.gl_problem()
    if problem:
        raise fail(ConfigError(f"render: {problem}"))
    try:
        run = load_run(run_dir)
        if run.trajectory is None:
            metric = "flight.max_position_error_m" if run.spec["mode"] == "mission" else "max_position_error_m"
            if sample is None:
                sample = int(run.results.loc[run.results[metric].idxmax(), "sample"])
            elif sample not in set(run.results["sample"]):
                raise ConfigError(f"--sample {sample}: not a sample of {run_dir} (0 to {len(run.results) - 1})")
            err.print(f"{run.kind} {run_dir}: no trajectory; re-flying sample {sample} (first call compiles)",
                      highlight=False)
            run = refly(run, sample)
    except ConfigError as e:
        raise fail(e) from None
    t0 = time.perf_counter()
    path, n = rd.render_run(run, out, width=width, height=height, fps=fps, camera=camera.value, seconds=seconds)
    err.print(f"wrote {path}: {n} frames {width}x{height} at {fps:g} fps in {time.perf_counter() - t0:.1f} s",
              highlight=False)
