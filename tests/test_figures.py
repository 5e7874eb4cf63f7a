"""The figures of a flight and of a mission, built from synthetic time series (no flight):
round-off is not magnified, every motor trace is told apart, legends lie off the data,
and a collision or divergence is marked where and when it happened."""

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_hex

from cooptele.reports import figures as figs
from cooptele.reports import mission_figures as mf
from cooptele.reports import style
from cooptele.tune import report as tune_report

from helpers import paper_cfg

K, DT = 400, 0.05  # 20 s of samples


def flight_log(n=3, seed=0):
    """StepLog-like arrays of a smooth flight: a round-off-level object torque and
    attitude error (nominal contacts), forces and thrusts of the paper's scale."""
    rng = np.random.default_rng(seed)
    t = np.arange(K) * DT
    s = t / t[-1]
    p_d = np.stack([-7 * s, -4 * np.sin(np.pi * s), 0 * s], -1)
    p = p_d + 0.02 * np.stack([np.sin(3 * t), np.cos(2 * t), 0 * t], -1)
    f_E = np.concatenate([np.stack([3 * np.sin(t), 2 * np.cos(t), 44 + 0 * t], -1),
                          1e-11 * rng.standard_normal((K, 3))], -1)
    f_alloc = np.stack([np.stack([0.3 * np.sin(t + i), 0.3 * np.cos(t + i), 14.7 + 0 * t], -1) for i in range(n)], 1)
    rpy = np.deg2rad(np.stack([np.stack([2 * np.sin(t + i), 2 * np.cos(t), 0.2 + 0 * t], -1) for i in range(n)], 1))
    thrust = 3.7 + 0.05 * np.sin(t[:, None, None] + np.arange(4)[None, None] + np.arange(n)[None, :, None])
    chi = -np.abs(rng.normal(5.0, 1.0, (K, n, 8)))
    return dict(t=t, p=p, p_d=p_d, pos_err=np.linalg.norm(p_d - p, axis=1), att_err=1e-13 * rng.random(K),
                f_E=f_E, f_alloc=f_alloc, vehicle_rpy=rpy, rotor_thrust=thrust, chi=chi)


def mission_log(end_s=None):
    """A flight log plus the haptic side; the mission is active until ``end_s``."""
    log = flight_log()
    t = log["t"]
    rng = np.random.default_rng(1)
    v3 = lambda a: a * np.stack([np.sin(t), np.cos(t), 0.1 * np.sin(2 * t)], -1)  # noqa: E731
    log.update(h_active=t < (np.inf if end_s is None else end_s), h_f_m=v3(2.0), h_x_m=v3(0.04), h_f_e=v3(0.2),
               h_f_o=np.zeros((K, 3)), h_d=0.5 + 0.3 * np.sin(t), h_d_res=0.45 + 0.3 * np.sin(t),
               h_v_o=0.1 * np.cos(t), h_f_h=v3(2.5) + 0.1 * rng.standard_normal((K, 3)), h_f_c=v3(2.0),
               h_p_hat=log["p"] + v3(0.05), h_visible=np.sin(t) > -0.8)
    return log


FLIGHT_DIVERGED = {"outcome": "DIVERGED", "diverged": True, "diverged_time_s": 4.07, "max_infeasible_run_s": 0.0}
MISSION_COLLIDED = {"outcome": "COLLIDED", "collided": True, "collision_time_s": 12.3,
                    "collision_part": "vehicle1.rotor2", "collision_obstacle": "box0",
                    "collision_point_m": [-0.6, -1.0, 0.0], "diverged_time_s": None, "t_f_s": None,
                    "flight": {"outcome": "COMPLETED", "diverged_time_s": None}}


def _time_axes(fig):
    """The primary axes of a time-series figure (twins have no title)."""
    return [a for a in fig.axes if a.get_title() and a.get_xlabel() != "x [m]"]


def _event_lines(ax, t, label):
    return [ln for ln in ax.get_lines() if ln.get_label() == label and np.allclose(ln.get_xdata(), [t, t])]


def test_a_round_off_signal_is_a_flat_line_at_zero_and_a_real_one_fills_its_axes(tmp_path):
    log = flight_log()
    fig = figs.fig7(log, tmp_path / "f7.png")
    assert (tmp_path / "f7.png").stat().st_size > 0
    force, torque = fig.axes[0], fig.axes[1]
    lo, hi = torque.get_ylim()
    assert hi - lo >= style.MIN_SPAN["N m"] * (1 - 1e-9), (lo, hi)  # 1e-11 N m of noise: not magnified
    assert abs(lo + hi) < 1e-6 * (hi - lo)  # centred on the signal: a flat line at 0
    lo, hi = force.get_ylim()
    data = log["f_E"][:, :3]
    assert hi - lo < 1.2 * (data.max() - data.min())  # a real signal keeps its autoscale
    att = figs.fig6(log, paper_cfg(), tmp_path / "f6.png").axes[2]
    assert att.get_title().startswith("(c)")
    lo, hi = att.get_ylim()
    assert hi - lo >= style.MIN_SPAN["deg"] * (1 - 1e-9) and abs(lo + hi) < 1e-6


@pytest.mark.parametrize("n", [3, 5])
def test_fig8_tells_every_rotor_of_every_vehicle_apart(tmp_path, n):
    fig = figs.fig8(flight_log(n), paper_cfg(), tmp_path / "f8.png")
    traces = [ln for a in fig.axes for ln in a.get_lines() if " rotor " in ln.get_label()]
    assert len(traces) == 4 * n
    assert len({(to_hex(ln.get_color()), ln.get_linestyle()) for ln in traces}) == 4 * n
    for i in range(n):  # one colour per vehicle, one line style per rotor
        mine = [ln for ln in traces if ln.get_label().startswith(f"vehicle {i} ")]
        assert len({to_hex(ln.get_color()) for ln in mine}) == 1
        assert len({ln.get_linestyle() for ln in mine}) == 4
    colours = {to_hex(traces[4 * i].get_color()) for i in range(n)}
    assert len(colours) == n
    for a in fig.axes:  # each motor panel's legend names its traces
        labels = [ln.get_label() for ln in a.get_lines() if " rotor " in ln.get_label()]
        if labels:
            assert [x.get_text() for x in a.get_legend().get_texts()][:4] == labels


def _overlap_px2(a, b):
    return max(0.0, min(a.x1, b.x1) - max(a.x0, b.x0)) * max(0.0, min(a.y1, b.y1) - max(a.y0, b.y0))


def tune_frames(seed=0):
    """A tune run's history (10 steps, three tuned elements of two parameters) and its
    validation frame: random search kept the initial gains (the same values), the
    gradient and CMA-ES moved."""
    import pandas as pd

    rng = np.random.default_rng(seed)
    steps = np.arange(10)
    history = pd.DataFrame({"step": steps, "objective": 0.1 / (1 + steps), "grad_norm": 0.02 / (1 + steps),
                            "gains.kp[0]": 1 + 0.1 * steps, "gains.kp[1]": 1 + 0.05 * steps,
                            "gains.kd[0]": 1 - 0.02 * steps})
    initial = rng.gamma(2.0, 0.03, 200), rng.gamma(1.0, 0.2, 200)
    runs = {"initial": initial, "tuned": (0.5 * initial[0], 0.3 * initial[1]), "random_search": initial,
            "cma_es": (0.45 * initial[0], 0.35 * initial[1])}
    vframes = pd.concat([pd.DataFrame({"label": lab, "tracking_performance_m": tr, "violation_steps": vi})
                         for lab, (tr, vi) in runs.items()], ignore_index=True)
    return history, vframes, [["gains.kp[0]", "gains.kp[1]"], ["gains.kd[0]"]]


FIGURES = {
    "fig6": lambda p, m: figs.fig6(flight_log(), paper_cfg(), p, m),
    "fig7": lambda p, m: figs.fig7(flight_log(), p, m),
    "fig8": lambda p, m: figs.fig8(flight_log(), paper_cfg(), p, m),
    "margins": lambda p, m: figs.fig_margins(flight_log(), p, m),
    "fig9": lambda p, m: mf.fig9(mission_log(12.3), p, True, m),
    "operator": lambda p, m: mf.fig_operator(mission_log(12.3), p, m),
    "path_views": lambda p, m: mf.fig_path3d(mission_log(12.3), paper_cfg(), p, m),
    "study": lambda p, m: mf.study_figure(
        [{"feedback": arm, "completed": j % 4 != 0, "t_f_s": 25.0 + j % 7, "tracking_performance_m": 0.01 * (1 + j % 3),
          "outcome": "COMPLETED" if j % 4 else "COLLIDED"} for arm in ("on", "off") for j in range(40)], p),
    "tuning": lambda p, m: tune_report.figure(*tune_frames(), p),
}


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_legends_lie_outside_every_axes_and_inside_the_figure(tmp_path, name):
    metrics = MISSION_COLLIDED if name in ("fig9", "operator", "path_views") else FLIGHT_DIVERGED
    fig = FIGURES[name](tmp_path / f"{name}.png", metrics)
    assert (tmp_path / f"{name}.png").stat().st_size > 0
    FigureCanvasAgg(fig).draw()  # the figure is closed: a canvas to lay it out again
    r = fig.canvas.get_renderer()
    legends = [a.get_legend() for a in fig.axes if a.get_legend() is not None] + list(fig.legends)
    assert legends
    frame = fig.bbox
    for leg in legends:
        lb = leg.get_window_extent(r)
        for a in fig.axes:
            assert _overlap_px2(lb, a.get_window_extent(r)) < 1.0, (name, [t.get_text() for t in leg.get_texts()])
        assert lb.x0 >= frame.x0 - 1 and lb.x1 <= frame.x1 + 1 and lb.y0 >= frame.y0 - 1 and lb.y1 <= frame.y1 + 1


def test_the_tuning_figure_names_methods_with_the_same_validation_values_in_one_entry(tmp_path):
    fig = tune_report.figure(*tune_frames(), tmp_path / "tuning.png")
    hist_axes = [a for a in fig.axes if a.get_ylabel() == "validation samples"]
    assert len(hist_axes) == 2
    for a in hist_axes:
        entries = [t.get_text() for t in a.get_legend().get_texts()]
        assert entries == ["initial gains = random search", "gradient (this tuner)", "CMA-ES"]
        # one histogram per entry, each in its method's own colour
        colors = [to_hex(p.get_edgecolor()) for p in a.patches]
        assert len(set(colors)) == 3 and len(a.patches) == 3


def test_a_diverged_flight_is_marked_on_each_figure_and_titled(tmp_path):
    log = flight_log()
    cfg = paper_cfg()
    label = "DIVERGED at 4.07 s"
    for fig in (figs.fig6(log, cfg, tmp_path / "6.png", FLIGHT_DIVERGED), figs.fig7(log, tmp_path / "7.png", FLIGHT_DIVERGED),
                figs.fig8(log, cfg, tmp_path / "8.png", FLIGHT_DIVERGED),
                figs.fig_margins(log, tmp_path / "m.png", FLIGHT_DIVERGED)):
        assert label in fig._suptitle.get_text()
        axes = _time_axes(fig)
        assert len(axes) >= 2
        for a in axes:
            assert len(_event_lines(a, 4.07, label)) == 1, a.get_title()
            if a.get_legend() is not None:
                assert label in [x.get_text() for x in a.get_legend().get_texts()]
    # the same flight completed: no marker, the verdict still in the title
    fig = figs.fig7(log, tmp_path / "ok.png", {"outcome": "COMPLETED", "diverged_time_s": None})
    assert "COMPLETED" in fig._suptitle.get_text()
    assert not any(ln.get_color() == style.EVENT_COLOR for a in fig.axes for ln in a.get_lines())


def test_a_collided_mission_is_marked_with_its_part_and_obstacle(tmp_path):
    log = mission_log(12.3)
    cfg = paper_cfg()
    full, short = "COLLIDED at 12.30 s: vehicle1.rotor2 / box0", "COLLIDED at 12.30 s"
    for fig in (mf.fig9(log, tmp_path / "9.png", True, MISSION_COLLIDED),
                mf.fig_operator(log, tmp_path / "o.png", MISSION_COLLIDED),
                figs.fig7(log, tmp_path / "7.png", MISSION_COLLIDED)):  # Figs. 6-8 of a mission too
        assert full in fig._suptitle.get_text()
        for a in _time_axes(fig):
            assert len(_event_lines(a, 12.3, short)) == 1, a.get_title()
    fig = mf.fig_path3d(log, cfg, tmp_path / "p.png", MISSION_COLLIDED)
    assert full in fig._suptitle.get_text()
    for a in fig.axes:  # the collision point, named
        assert [ln for ln in a.get_lines() if ln.get_label() == full]


@pytest.mark.parametrize("metrics, label, t", [
    (FLIGHT_DIVERGED, "DIVERGED at 4.07 s", 4.07),
    (MISSION_COLLIDED, "COLLIDED at 12.30 s: vehicle1.rotor2 / box0", 12.3),
    ({"outcome": "INFEASIBLE_ALLOCATION", "diverged_time_s": None, "max_infeasible_run_s": 0.5},
     "INFEASIBLE_ALLOCATION for 0.50 s in a row", None),
    ({"outcome": "COMPLETED", "t_f_s": 30.89, "collision_time_s": None, "diverged_time_s": None},
     "COMPLETED at t_f = 30.89 s", None),
    ({"outcome": "TIMED_OUT", "time_limit_s": 60.0}, "TIMED_OUT at the 60 s limit", None),
])
def test_the_verdict_is_read_from_flight_and_mission_metrics(metrics, label, t):
    ev = style.event(metrics)
    assert ev.label == label and ev.t == t
    assert ev.failed == (metrics["outcome"] in ("DIVERGED", "COLLIDED", "INFEASIBLE_ALLOCATION"))
    assert style.event(None) is None
