"""Black-box baselines at the gradient's budget: random search and CMA-ES (pycma).

Budget in forward-equivalent evaluations: one forward window of the training batch is 1;
a window reached by flying the windows before it costs 1 each; a gradient costs what the
run measured (its wall time over a forward window's, on the same batch and window).
Both methods see the same objective as the gradient: generation ``g`` is scored on the
window the placement gives for ``g`` (every candidate of a generation on the same window
and samples, so that they are ranked on common random numbers).
"""

from __future__ import annotations

import numpy as np

from cooptele.tune import windows


def _evaluate(problem, draws, theta, window):
    ep, carry = problem.start(theta, draws)
    carry = problem.reach(theta, ep, carry, window)
    return float(problem.forward(theta, ep, carry, window)[0]), window + 1


def _generation_window(tune, g):
    h = tune.spec.horizon
    return windows.index(h.placement, g, tune.n_windows, tune.spec.train.seed)


def random_search(problem, draws, budget: float, spec) -> dict:
    """Uniform candidates in the box of theta; each generation also re-scores the incumbent
    on its window (counted), which stays unless a candidate beats it there."""
    tune, space = problem.tune, problem.space
    rng = np.random.default_rng(spec.seed)
    lo, hi = space.bounds()
    best = space.theta0()
    spent, g, trace = 0.0, 0, []
    while True:
        w = _generation_window(tune, g)
        cost = (spec.population + 1) * (w + 1)
        if spent + cost > budget + 1e-9:
            break
        cands = [best] + [rng.uniform(lo, hi) for _ in range(spec.population)]
        scores = []
        for th in cands:
            s, c = _evaluate(problem, draws, th, w)
            scores.append(s)
            spent += c
        i = int(np.argmin(scores))
        best = cands[i]
        trace.append({"generation": g, "window": w, "evals": spent, "best": float(scores[i])})
        g += 1
    return {"theta": best, "evals": spent, "generations": g, "trace": trace}


def cma_es(problem, draws, budget: float, spec) -> dict:
    """pycma's CMA-ES from the initial gains, step ``sigma`` in theta (log) units, within the
    bounds; the answer is its distribution mean (``xfavorite``)."""
    import cma

    tune, space = problem.tune, problem.space
    lo, hi = space.bounds()
    es = cma.CMAEvolutionStrategy(space.theta0(), spec.sigma,
                                  {"popsize": spec.population, "bounds": [list(lo), list(hi)], "seed": spec.seed + 1,
                                   "verbose": -9})
    spent, g, trace = 0.0, 0, []
    while True:
        w = _generation_window(tune, g)
        cost = spec.population * (w + 1)
        if spent + cost > budget + 1e-9:
            break
        cands = es.ask()
        scores = []
        for th in cands:
            s, c = _evaluate(problem, draws, np.asarray(th), w)
            scores.append(s)
            spent += c
        es.tell(cands, scores)
        trace.append({"generation": g, "window": w, "evals": spent, "best": float(np.min(scores))})
        g += 1
    theta = space.project(np.asarray(es.result.xfavorite, float))
    return {"theta": theta, "evals": spent, "generations": g, "trace": trace}


METHODS = {"random_search": random_search, "cma_es": cma_es}
