"""The tune run's report: a markdown table (initial, tuned, baselines on the validation set,
paired bootstrap intervals) and one figure (objective and parameters over the steps,
before/after distributions)."""

from __future__ import annotations

import numpy as np

from cooptele.fileio import save_figure
from cooptele.reports import style
from cooptele.tune.validate import MISSION_REPORTED, REPORTED

LABELS = {"initial": "initial gains", "tuned": "gradient (this tuner)", "random_search": "random search",
          "cma_es": "CMA-ES"}


def _fmt(x: float) -> str:
    return "nan" if x is None or not np.isfinite(x) else f"{x:.4g}"


def markdown(report: dict, tune) -> str:
    """The comparison table: each method's validation mean, its paired difference from the
    initial gains with a 95 % bootstrap interval, and the reduction factor initial / method."""
    mission = tune.spec.mode == "mission"
    cols = dict(REPORTED, **(MISSION_REPORTED if mission else {}))
    v = report["validation"]
    n = next(iter(v["initial"].values()))["n"]
    cost = report["cost"]
    rate = (f"a gradient counted as {cost['gradient_in_forwards']:.2f} forward windows, measured at "
            f"{cost['measured_in_forwards']:.2f}" if "measured_in_forwards" in cost else
            f"a gradient measured at {cost['gradient_in_forwards']:.2f} forward windows")
    lines = [f"# Tuning `{report['name']}`", "",
             f"{report['steps']} gradient steps, {report['evals']:.1f} forward-equivalent evaluations "
             f"({rate}), "
             f"{report['wall_s']:.0f} s wall on {', '.join(report['devices'])}; validation: {n} samples, "
             "full-length flights, common random numbers.", ""]
    for c, (label, unit) in cols.items():
        if c not in v["initial"]:
            continue
        rows = []
        for lab, row in v.items():
            b = row.get(c, {})
            if not b.get("n"):
                continue
            ev = report["evals"] if lab == "tuned" else report.get("baseline", {}).get(lab, {}).get("evals", 0)
            ci, rci = b["difference_ci"], b["reduction_ci"]
            rows.append(f"| {LABELS.get(lab, lab)} | {ev:.0f} | {_fmt(b['value'])} | {_fmt(b['difference'])} "
                        f"[{_fmt(ci[0])}, {_fmt(ci[1])}] | {_fmt(b['reduction'])} [{_fmt(rci[0])}, {_fmt(rci[1])}] |")
        if rows:  # a metric no sample has (a time to complete when none completed) gets no table
            lines += [f"**{label}** ({unit})", "",
                      "| method | evals | mean | difference vs initial [95 % CI] | reduction initial/method [95 % CI] |",
                      "| --- | ---: | ---: | --- | --- |", *rows, ""]
    lines += [f"Winner on the validation set (lowest mean score): **{LABELS.get(report['winner'], report['winner'])}**.",
              "", "| parameter | initial | tuned |" + "".join(f" {LABELS[m]} |" for m in report.get("baseline", {})),
              "| --- | --- | --- |" + " --- |" * len(report.get("baseline", {}))]
    for name in report["initial"]:
        r = lambda x: np.round(np.asarray(x, float), 4).tolist()
        lines.append(f"| {name} | {r(report['initial'][name])} | {r(report['tuned'][name])} |"
                     + "".join(f" {r(b['values'][name])} |" for b in report.get("baseline", {}).values()))
    return "\n".join(lines) + "\n"


def _distributions(vframes, col) -> list[tuple[str, str, np.ndarray]]:
    """(legend label, colour, finite values) of each method on the validation set, in the
    order of LABELS; methods with the same values (a baseline that kept the initial gains)
    share one entry, "initial gains = random search", since one histogram would hide the other."""
    groups: list[tuple[list[str], str, np.ndarray]] = []
    for k, lab in enumerate(LABELS):
        rows = vframes["label"] == lab
        if not rows.any():
            continue
        d = np.asarray(vframes.loc[rows, col], float)
        for names, _, other in groups:
            if np.array_equal(d, other, equal_nan=True):
                names.append(LABELS[lab])
                break
        else:
            groups.append(([LABELS[lab]], f"C{k}", d))
    return [(" = ".join(names), color, d[np.isfinite(d)]) for names, color, d in groups]


def figure(history, vframes, columns, path):
    """Objective and gradient norm, the tuned parameters (relative to their initial values),
    and the validation distributions of tracking and violations of every method.

    Args:
      history: the run's ``history.parquet`` frame (``step``, ``objective``, ``grad_norm``
        and a column per tuned element).
      vframes: the run's ``validation.parquet`` frame (``label`` names the method).
      columns: the history columns of each tuned parameter, one list per parameter (one
        line style each, one colour per element).
    Returns the (closed) figure, saved to ``path``."""
    fig, axes = style.subplots(2, 2, figsize=(13, 7))
    ax = axes[0, 0]
    ax.plot(history["step"], history["objective"], label="objective (window)")
    ax.set_xlabel("step")
    ax.set_ylabel("objective")
    ax2 = ax.twinx()
    ax2.semilogy(history["step"], history["grad_norm"], color="0.6", lw=0.8, label="|gradient|")
    ax2.set_ylabel("|gradient|")
    ax.set_title("objective over the steps")
    ax = axes[0, 1]
    styles = ("-", "--", ":", "-.")
    for k, cols in enumerate(columns):
        for j, lab in enumerate(cols):
            x = np.asarray(history[lab], float)
            ax.plot(history["step"], x / x[0], lw=1.0, ls=styles[k % len(styles)], color=f"C{j % 10}", label=lab)
    ax.set_xlabel("step")
    ax.set_ylabel("value / initial")
    ax.set_title("tuned parameters")
    for a, col, label in ((axes[1, 0], "tracking_performance_m", "tracking (1/t_f) int |x~| dt (m)"),
                          (axes[1, 1], "violation_steps", "summed violation fractions (9)-(12)")):
        dists = _distributions(vframes, col)
        allv = np.concatenate([d for _, _, d in dists])
        bins = np.linspace(allv.min(), allv.max() + 1e-12, 40)
        for name, color, d in dists:
            a.hist(d, bins=bins, histtype="step", lw=1.2, color=color, label=name)
        a.set_xlabel(label)
        a.set_ylabel("validation samples")
    style.legend_outside(axes[0, 0], ax2)
    style.legend_outside(axes[0, 1], fontsize=6, ncol=1 + sum(map(len, columns)) // 8)
    for a in axes[1]:
        style.legend_outside(a, fontsize=7)
    save_figure(fig, path, dpi=120)
    style.plt.close(fig)
    return fig
