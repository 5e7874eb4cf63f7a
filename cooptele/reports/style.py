"""What every figure shares: y spans that do not magnify round-off, legends off the
data, the run's verdict in the title and its collision or divergence marked in time.

``metrics`` is the dict of a run's ``metrics.json``: a scripted flight's
(:func:`cooptele.sim.metrics.to_dict`: ``outcome``, ``diverged_time_s``, ...) or a
mission's (:func:`cooptele.sim.mission.metrics_dict`: ``outcome``, ``collision_time_s``,
``collision_part``, ``collision_obstacle``, ``diverged_time_s``, ``t_f_s``, ...).
"""

from __future__ import annotations

import dataclasses

import matplotlib

if "inline" not in matplotlib.get_backend():  # a notebook keeps its inline figures
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.transforms import ScaledTranslation  # noqa: E402

# Smallest y span shown, per unit of the plotted quantity: a panel whose data vary by
# less is drawn in a window this tall centred on them, so a signal that is zero up to
# round-off (1e-11 N m) is a flat line at 0, not noise filling the axes. Each is small
# beside the quantity's scale in the paper's mission: the team weighs 44 N and a
# rotor's limit is 7 N; 10 % contact offsets leave ~0.6 N m of unmodelled torque and
# tilt the barrel by degrees; the paper's bound on |x~| is 0.30 m.
MIN_SPAN = {
    "N": 1.0,
    "N m": 0.1,
    "deg": 1.0,
    "m": 0.05,
    "mm": 1.0,
    "m/s": 0.05,
    "1": 0.05,  # a ratio (|x~|/r)
}

FAILED = ("COLLIDED", "DIVERGED", "INFEASIBLE_ALLOCATION")
EVENT_COLOR = "red"


def figure(**kw):
    """A figure with constrained layout (it leaves room for legends outside the axes)."""
    return plt.figure(layout="constrained", **kw)


def subplots(*args, **kw):
    return plt.subplots(*args, layout="constrained", **kw)


def floor_span(ax, unit: str) -> None:
    """Widen the y limits to at least ``MIN_SPAN[unit]`` about their centre (call after plotting)."""
    span = MIN_SPAN[unit]
    lo, hi = ax.get_ylim()
    if hi - lo < span:
        c = 0.5 * (lo + hi)
        ax.set_ylim(c - 0.5 * span, c + 0.5 * span)


def legend_outside(ax, *twins, **kw):
    """One legend of ``ax`` (and its twin axes) to the right of the axes, clear of the
    twins' tick labels; constrained layout makes room for it. None when nothing is labelled."""
    handles, labels = [], []
    for a in (ax, *twins):
        h, lab = a.get_legend_handles_labels()
        handles += h
        labels += lab
    if not handles:
        return None
    fig = ax.figure
    dx = 4.0  # pt beyond the right spine, or beyond the twins' y axes
    if twins:
        r = fig.canvas.get_renderer()
        right = ax.get_window_extent(r).x1
        extra = max(t.yaxis.get_tightbbox(r).x1 - right for t in twins)
        dx += max(extra, 0.0) * 72.0 / fig.dpi
    where = ax.transAxes + ScaledTranslation(dx / 72.0, 0.0, fig.dpi_scale_trans)
    kw = {"fontsize": 8, **kw}
    return (twins[-1] if twins else ax).legend(handles, labels, loc="upper left", bbox_to_anchor=(1.0, 1.0),
                                               bbox_transform=where, borderaxespad=0.0, **kw)


@dataclasses.dataclass(frozen=True)
class Event:
    """How a run ended: ``outcome`` (an Outcome name), the time of its collision or
    divergence (None when it has none), the words that name it (``label``: the figure
    titles) and their first part (``short``, e.g. "COLLIDED at 12.30 s": the legends)."""

    outcome: str
    t: float | None
    label: str

    @property
    def short(self) -> str:
        return self.label.split(":")[0]

    @property
    def failed(self) -> bool:
        return self.outcome in FAILED


def _get(metrics, key):
    v = metrics.get(key)
    if v is None and isinstance(metrics.get("flight"), dict):
        v = metrics["flight"].get(key)
    return v


def event(metrics: dict | None) -> Event | None:
    """The verdict of a flight's or a mission's metrics dict, None without metrics."""
    if not metrics or "outcome" not in metrics:
        return None
    out = str(metrics["outcome"])
    t_col, t_div = metrics.get("collision_time_s"), metrics.get("diverged_time_s")
    if out == "COLLIDED" and t_col is not None:
        who = " / ".join(str(x) for x in (metrics.get("collision_part"), metrics.get("collision_obstacle"))
                         if x is not None)
        return Event(out, float(t_col), f"COLLIDED at {t_col:.2f} s" + (f": {who}" if who else ""))
    if out == "DIVERGED" and t_div is not None:
        return Event(out, float(t_div), f"DIVERGED at {t_div:.2f} s")
    if out == "INFEASIBLE_ALLOCATION":
        run = _get(metrics, "max_infeasible_run_s")
        return Event(out, None, out + (f" for {run:.2f} s in a row" if run is not None else ""))
    if out == "COMPLETED" and metrics.get("t_f_s") is not None:
        return Event(out, None, f"COMPLETED at t_f = {metrics['t_f_s']:.2f} s")
    if out == "TIMED_OUT" and metrics.get("time_limit_s") is not None:
        return Event(out, None, f"TIMED_OUT at the {metrics['time_limit_s']:g} s limit")
    return Event(out, None, out)


def mark_event(ax, ev: Event | None, t_end: float | None = None) -> None:
    """A vertical line at the collision or divergence time, labelled with the event
    (it enters the axes' legend), and the frozen time after it shaded."""
    if ev is None or ev.t is None:
        return
    ax.axvline(ev.t, color=EVENT_COLOR, lw=1.3, label=ev.short)
    if t_end is not None and t_end > ev.t:
        ax.axvspan(ev.t, t_end, color=EVENT_COLOR, alpha=0.08, lw=0)


def title(fig, what: str, ev: Event | None) -> None:
    """The figure's title: what it shows and, with metrics, the run's verdict."""
    if ev is None:
        fig.suptitle(what)
    else:
        fig.suptitle(f"{what}: {ev.label}", color=EVENT_COLOR if ev.failed else "black")


def vehicle_color(i: int) -> str:
    """One colour per vehicle, the same in every figure."""
    return f"C{i % 10}"


ROTOR_STYLES = ("-", "--", "-.", ":")


def finite_end(t) -> float | None:
    t = np.asarray(t)
    return float(t[-1]) if t.size else None
