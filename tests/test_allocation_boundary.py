"""The allocator's verdict near the capacity boundary, against Clarabel (f64, tol 1e-8).

Random steps of 3, 4 and 6 vehicles on the cylinder and on a box
(:mod:`cooptele.testing.boundary_problems`), each with its wrench moved along a random
direction to a distance delta from the largest wrench the team can give there (delta: a
fraction of that ray's feasible interval, log-uniform in [1e-7, 0.1]). No problem
Clarabel solves may come back INFEASIBLE in float64; in float32 at most 1 in 1000 of
those within 1e-3 of the boundary. One compiled allocator per vehicle count and
precision (both shapes of a count share it: the solver call reads the program only).
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("clarabel")

from cooptele.allocation import ipm  # noqa: E402
from cooptele import solver  # noqa: E402
from cooptele.allocation.problem import Status  # noqa: E402
from cooptele.testing import boundary_problems as bp  # noqa: E402
from cooptele.testing import clarabel_ref  # noqa: E402

COUNTS = {3: ("cylinder3", "box3"), 4: ("cylinder4", "box4"), 6: ("cylinder6", "box6")}


@functools.cache
def problems(per_team: int, seed: int, counts=tuple(COUNTS)):
    """{n: (programs, ConeDims, eliminations, warm starts, delta, Clarabel solved)}: the
    allocator's program (16) of every problem (ipm.program), both teams of n concatenated,
    for the vehicle counts ``counts``."""
    out = {}
    for n in counts:
        teams = COUNTS[n]
        parts, deltas, solved = [], [], []
        for j, name in enumerate(teams):
            params = bp.team_params(name)
            probs, d = bp.draw(params, jax.random.fold_in(jax.random.PRNGKey(seed), 10 * n + j), per_team)
            t_star = bp.capacity(params, probs, d)
            delta = 10.0 ** np.random.default_rng([seed, n, j]).uniform(-7.0, -1.0, per_team)
            ok = np.isfinite(t_star)
            probs = bp.at_distance(probs, d, np.where(ok, t_star, 0.0), delta)
            prog, dims, elim, x0 = jax.vmap(lambda p, params=params: ipm.program(params, p))(probs)
            ref = [clarabel_ref.solve(jax.tree.map(lambda a: np.asarray(a[i]), prog), dims, 1e-8)[1]
                   for i in range(per_team)]
            parts.append(jax.tree.map(np.asarray, (prog, elim, x0)))
            deltas.append(delta)
            solved.append(ok & np.array([r == "Solved" for r in ref]))
        prog, elim, x0 = jax.tree.map(lambda *a: np.concatenate(a), *parts)
        out[n] = (prog, dims, elim, x0, np.concatenate(deltas), np.concatenate(solved))
    return out


def statuses(data, dtype):
    """{n: status of every problem} by the allocator's solver call (ipm.allocate's, batched)."""
    out = {}
    for n, (prog, dims, elim, x0, _, _) in data.items():
        args = jax.tree.map(lambda a: jnp.asarray(a, dtype), (prog, x0, elim))
        solve = jax.jit(lambda p, x, e, dims=dims: solver.solve_batch(p, dims, x0=x, elim=e, settings=ipm.settings_for(dtype)))
        out[n] = np.asarray(solve(*args)[1].status)
    return out


def flagged(data, dtype, within=None):
    """(problems Clarabel solves [within ``within`` of the boundary], of them flagged INFEASIBLE)."""
    st = statuses(data, dtype)
    total = bad = 0
    for n, status in st.items():
        delta, solved = data[n][4], data[n][5]
        sel = solved if within is None else solved & (delta <= within)
        total += int(sel.sum())
        bad += int(np.sum(sel & (status == Status.INFEASIBLE)))
    return total, bad


@pytest.mark.slow
def test_no_feasible_problem_near_the_boundary_is_called_infeasible():
    """240 problems of three vehicles (120 on the cylinder, 120 on the box; one compiled
    solver per precision): none of those Clarabel solves flagged INFEASIBLE in float64; in
    float32 at most one of the ~160 within 1e-3 of the boundary (42 s: in the slow tier,
    beside the check of every team and of the rate of 1 in 1000)."""
    data = problems(120, 0, counts=(3,))
    total, bad = flagged(data, jnp.float64)
    assert total >= 220, total  # Clarabel solves (nearly) all: the problems are feasible
    assert bad == 0, bad
    near, bad32 = flagged(data, jnp.float32, within=1e-3)
    assert near >= 130, near
    assert bad32 <= 1, (bad32, near)


@pytest.mark.slow
def test_float32_calls_at_most_one_in_a_thousand_infeasible_within_1e3_of_the_boundary():
    """3000 problems (500 per team), ~2000 of them within 1e-3 of the boundary: at most 1
    in 1000 of those flagged INFEASIBLE in float32, none of all Clarabel solves in float64."""
    data = problems(500, 1)
    total, bad = flagged(data, jnp.float64)
    assert total >= 2700 and bad == 0, (total, bad)
    near, bad32 = flagged(data, jnp.float32, within=1e-3)
    assert near >= 1500, near
    assert bad32 <= near / 1000, (bad32, near)
