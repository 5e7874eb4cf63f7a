"""Allocation problems (16) of real teams near the boundary of what they can give, for
tests (never imported by the product).

A team is configs/paper.yaml with a vehicle count and an object shape (:data:`TEAMS`).
:func:`draw` poses random steps of it: the object tilted up to 20 deg, a common
acceleration up to 2 m/s^2 (both enter the vehicles' predicted loads w and the team's
weight wrench w_0), f_{k-1} near the least-norm hover split, epsilon in [0.05, 1], and a
random wrench direction d (force and torque). :func:`capacity` finds, with Clarabel, the
largest t* for which f_E = w_0 + t d is within reach (every constraint of (16) kept),
and :func:`at_distance` places f_E = w_0 + t* (1 - delta) d: delta is the distance to
the capacity boundary as a fraction of the feasible interval [0, t*] of that ray.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from cooptele.allocation import ipm
from cooptele.allocation.problem import AllocationProblem
from cooptele.model.params import GRAVITY, FlightParams, flight_params
from cooptele.solver import ConeDims, ConeProgram

_PAPER = Path(__file__).resolve().parents[2] / "configs" / "paper.yaml"
_BOX = {"object.shape": "box", "object.size": [0.24, 0.24, 0.30]}

# Teams (dotted overrides of configs/paper.yaml): 3, 4 and 6 vehicles on the cylinder and
# on a box. Six vehicles need longer tools on the barrel, and a larger box with two
# contacts on each of three faces, for their rotor discs not to overlap.
TEAMS = {
    "cylinder3": {},
    "cylinder4": {"vehicles.count": 4},
    "cylinder6": {"vehicles.count": 6, "contacts.tool_length": 0.45},
    "box3": _BOX,
    "box4": {**_BOX, "vehicles.count": 4},
    "box6": {"object.shape": "box", "object.size": [0.8, 0.8, 0.30], "vehicles.count": 6,
             "contacts.azimuths_deg": [-35, 35, 90, 145, 215, 270]},
}


def team_params(name: str, dtype=jnp.float64) -> FlightParams:
    """FlightParams of a team of :data:`TEAMS` (allocation.solver ipm)."""
    from cooptele.config import load_config, validate

    cfg = validate(load_config(_PAPER).model_dump(), {**TEAMS[name], "allocation.solver": "ipm", "contacts.offsets": None})
    return flight_params(cfg, dtype)


def _unit(v):
    return v / jnp.linalg.norm(v, axis=-1, keepdims=True)


def draw(params: FlightParams, key, count: int):
    """(AllocationProblem batch (count,) with f_E = w_0, directions d (count, 6)).

    The problems are posed at the anchor w_0 (the team's weight and inertial wrench of
    the drawn tilt and acceleration); :func:`at_distance` moves f_E along d."""
    team, n = params.nominal, params.n
    dt = team.G.dtype
    ks = jax.random.split(key, 8)
    U = lambda k, shape, lo, hi: jax.random.uniform(k, shape, dt, lo, hi)  # noqa: E731
    tilt = jnp.deg2rad(20.0) * jnp.sqrt(U(ks[0], (count,), 0.0, 1.0))
    az = U(ks[1], (count,), 0.0, 2 * np.pi)
    up = jnp.stack([jnp.sin(tilt) * jnp.cos(az), jnp.sin(tilt) * jnp.sin(az), jnp.cos(tilt)], -1)  # world z, object frame
    acc = _unit(jax.random.normal(ks[2], (count, 3), dt)) * U(ks[3], (count, 1), 0.0, 2.0)
    a_g = GRAVITY * up + acc  # (count, 3) what the thrust must give per kg, object frame
    w = params.vehicle.mass * jnp.broadcast_to(a_g[:, None, :], (count, n, 3))
    force = team.mass * a_g
    w0 = jnp.concatenate([force, team.mass * jnp.cross(team.com, a_g)], -1)
    f_hover = jnp.einsum("ij,bj->bi", team.G_pinv, w0).reshape(count, n, 3)
    f_prev = f_hover + U(ks[4], (count, n, 3), -2.0, 2.0)
    eps = U(ks[5], (count,), 0.05, 1.0)
    d_f = jax.random.normal(ks[6], (count, 3), dt) * (0.5 * GRAVITY * team.mass)
    d_t = jax.random.normal(ks[7], (count, 3), dt) * 2.0
    probs = AllocationProblem(f_E=w0, f_prev=f_prev, w=w, epsilon=eps, u=_unit(f_prev))
    return probs, jnp.concatenate([d_f, d_t], -1)


def programs(params: FlightParams, probs: AllocationProblem):
    """(ConeProgram batch, ConeDims) of a batch of problems, as the ipm allocator poses them."""
    prog, dims, _, _ = jax.vmap(lambda p: ipm.program(params, p))(probs)
    return prog, dims


def _ray_program(prog: ConeProgram, dims: ConeDims, d):
    """max t s.t. A f - t d = b, the cones of prog, 0 <= t <= 1e3 (variables (f, t))."""
    n = prog.q.shape[0]
    z = np.zeros((prog.G.shape[0], 1))
    bound = np.zeros((2, n + 1))
    bound[0, -1], bound[1, -1] = -1.0, 1.0  # -t <= 0, t <= 1e3
    G = np.vstack([bound, np.hstack([prog.G, z])])
    h = np.concatenate([[0.0, 1e3], prog.h])
    P = np.zeros((n + 1, n + 1))
    q = np.zeros(n + 1)
    q[-1] = -1.0
    ray = ConeProgram(P=P, q=q, A=np.hstack([prog.A, -np.asarray(d)[:, None]]), b=prog.b, G=G, h=h)
    return ray, ConeDims(n_lin=dims.n_lin + 2, soc=dims.soc)


def capacity(params: FlightParams, probs: AllocationProblem, d, tol=1e-10):
    """t* (count,) of each problem's ray w_0 + t d by Clarabel (NaN where w_0 itself is out of
    reach or Clarabel does not solve the ray)."""
    from cooptele.testing import clarabel_ref

    prog, dims = programs(params, probs)
    prog = jax.tree.map(lambda a: np.asarray(a, np.float64), prog)
    d = np.asarray(d, np.float64)
    out = np.full(d.shape[0], np.nan)
    for i in range(d.shape[0]):
        one = jax.tree.map(lambda a: a[i], prog)
        ray, rdims = _ray_program(one, dims, d[i])
        # the anchor row block first: the two bounds on t are linear rows, ahead of the program's
        x, status, _, _ = clarabel_ref.solve(ray, rdims, tol)
        if status == "Solved" and x[-1] > 0:
            out[i] = x[-1]
    return out


def at_distance(probs: AllocationProblem, d, t_star, delta) -> AllocationProblem:
    """The problems with f_E = w_0 + t* (1 - delta) d (delta (count,): fraction of [0, t*])."""
    t = jnp.asarray(t_star * (1.0 - np.asarray(delta)), probs.f_E.dtype)
    return probs.replace(f_E=probs.f_E + t[:, None] * jnp.asarray(d, probs.f_E.dtype))


__all__ = ["TEAMS", "at_distance", "capacity", "draw", "programs", "team_params"]
