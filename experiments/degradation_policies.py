"""Degradation policies for a wrench out of reach, flown on the stressed case.

The stressed variant of configs/paper.yaml (10 deg joint cone, 4 kg object, the mission
in 16 s, contacts offset by up to 10 %: ``sample_offsets(PRNGKey(seed), 3, 0.1 x size)``)
is flown with the closed form, with the ``ipm`` allocator as shipped, and with allocators
that pose the same program (16) (``ipm.program``) and solve it with Clarabel (Python, via
``jax.pure_callback``), each step that Clarabel finds out of reach re-solved by one policy:

- ``least_squares``: every constraint kept, min J + rho/2 |G f - f_E|^2;
- ``force_first`` / ``torque_first``: the same with the torque (force) rows weighted 1e-3;
- ``vertical_and_torque_first``: the horizontal force rows (object frame) weighted 1e-3;
- ``scaled``: every constraint kept, the largest step t in [0, 1] from the last applied
  wrench G f_{k-1} towards f_E, G f = G f_{k-1} + t (f_E - G f_{k-1});
- ``cones_give_way``: the wrench first, the joint cones (9) relaxed by the least amount
  (rho_s/2 |v|^2), (10)-(12) kept: the policy ``ipm`` implements.

Writes one JSON (diverged, its time, max position error, INFEASIBLE steps, the worst cone
margin) per policy::

    .venv/bin/python -m experiments.degradation_policies --out docs/results/allocation/degradation_policies.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from cooptele import allocation  # noqa: E402
from cooptele.allocation import ipm  # noqa: E402
from cooptele.allocation.problem import AllocationInfo, Status  # noqa: E402
from cooptele.config import load_config  # noqa: E402
from cooptele.model.geometry import sample_offsets  # noqa: E402
from cooptele.sim import build, loop  # noqa: E402
from cooptele.solver import ConeDims, ConeProgram  # noqa: E402
from cooptele.testing import clarabel_ref  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
STRESSED = {"vehicles.cone_half_angle_deg": 10.0, "object.mass": 4.0, "contacts.offset_fraction": 0.1,
            "reference.duration": 16.0, "flight.duration": 18.0}
RHO, RHO_S = 1e6, 1e3
WEIGHTS = {"least_squares": [1, 1, 1, 1, 1, 1], "force_first": [1, 1, 1, 1e-3, 1e-3, 1e-3],
           "torque_first": [1e-3, 1e-3, 1e-3, 1, 1, 1], "vertical_and_torque_first": [1e-3, 1e-3, 1, 1, 1, 1]}
POLICIES = (*WEIGHTS, "scaled", "cones_give_way")


def _solve(P, q, A, b, G, h, dims):
    return clarabel_ref.solve(ConeProgram(P=P, q=q, A=A, b=b, G=G, h=h), dims, 1e-8)[:2]


def _degrade(policy, P, q, A, b, G, h, f_prev, dims):
    n = P.shape[0]
    none = np.zeros((0, n))
    if policy in WEIGHTS:
        w = np.asarray(WEIGHTS[policy], float)
        return _solve(P + RHO * A.T @ (w[:, None] * A), q - RHO * A.T @ (w * b), none, np.zeros(0), G, h, dims)[0]
    if policy == "cones_give_way":
        x, _, _ = clarabel_ref.soft_elastic(ConeProgram(P=P, q=q, A=A, b=b, G=G, h=h), dims, RHO, RHO_S, 1e-8)
        return x
    # scaled: variables (f, t), max t with A f = a + t (b - a), 0 <= t <= 1, the cones of (16)
    a = A @ f_prev
    rows = np.zeros((2, n + 1))
    rows[0, -1], rows[1, -1] = -1.0, 1.0
    Gs = np.vstack([np.hstack([G[: dims.n_lin], np.zeros((dims.n_lin, 1))]), rows,
                    np.hstack([G[dims.n_lin:], np.zeros((G.shape[0] - dims.n_lin, 1))])])
    hs = np.concatenate([h[: dims.n_lin], [0.0, 1.0], h[dims.n_lin:]])
    qs = np.zeros(n + 1)
    qs[-1] = -1.0
    y, st = _solve(np.zeros((n + 1, n + 1)), qs, np.hstack([A, -(b - a)[:, None]]), a, Gs, hs,
                   ConeDims(n_lin=dims.n_lin + 2, soc=dims.soc))
    if st != "Solved":
        return f_prev
    x, st = _solve(P, q, A, a + y[-1] * (1 - 1e-6) * (b - a), G, h, dims)
    return x if st == "Solved" else y[:n]


def clarabel_allocator(policy):
    def allocate(params, prob):
        prog, dims, _, _ = ipm.program(params, prob)

        def host(P, q, A, b, G, h, f_prev):
            P, q, A, b, G, h, f_prev = (np.asarray(v, float) for v in (P, q, A, b, G, h, f_prev))
            x, st = _solve(P, q, A, b, G, h, dims)
            if st == "Solved":
                return x, np.int32(Status.CONVERGED)
            return _degrade(policy, P, q, A, b, G, h, f_prev, dims), np.int32(Status.INFEASIBLE)

        shapes = (jax.ShapeDtypeStruct(prog.q.shape, prog.q.dtype), jax.ShapeDtypeStruct((), jnp.int32))
        x, status = jax.pure_callback(host, shapes, prog.P, prog.q, prog.A, prog.b, prog.G, prog.h,
                                      prob.f_prev.reshape(-1))
        res = jnp.linalg.norm(prog.A @ x - prog.b)
        zero = jnp.zeros((), x.dtype)
        return x.reshape(-1, 3), AllocationInfo(status=status, iterations=jnp.asarray(0, jnp.int32),
                                                wrench_residual=res, primal_res=zero, dual_res=zero)

    return allocate


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--policies", nargs="*", default=["closed_form", "ipm", *POLICIES])
    ap.add_argument("--out", type=Path, default=ROOT / "runs/bench/degradation_policies.json")
    args = ap.parse_args(argv)
    for p in POLICIES:
        allocation.register(f"clarabel_{p}", clarabel_allocator(p), enforces=True)
    rows = {}
    for name in args.policies:
        solver = name if name in ("closed_form", "ipm") else f"clarabel_{name}"
        cfg = load_config(ROOT / "configs/paper.yaml", {**STRESSED, "allocation.solver": solver})
        s = build.setup(cfg)
        off = sample_offsets(jax.random.PRNGKey(args.seed), cfg.vehicles.count,
                             cfg.contacts.offset_fraction * cfg.object.characteristic_size)
        t0 = time.perf_counter()
        m, log = jax.jit(loop.fly)(s.model, s.params, s.sample(off), s.ref_p, s.ref_v)
        st = np.asarray(log.alloc_status)
        rows[name] = {"diverged": bool(m.diverged), "diverged_time_s": None if not bool(m.diverged) else float(m.diverged_time_s),
                      "max_position_error_m": float(m.max_position_error_m),
                      "infeasible_steps": int(np.sum(st == Status.INFEASIBLE)), "steps": int(st.size),
                      "worst_cone_margin_N": float(m.worst_margin[0]),
                      "cone_violated_fraction": float(m.violation_fraction[0]), "wall_s": time.perf_counter() - t0}
        print(name, rows[name], flush=True)
    report = {"experiment": "degradation policies on the stressed case", "scenario": STRESSED,
              "offsets": f"sample_offsets(PRNGKey({args.seed}), 3, 0.1 x characteristic size)",
              "rho": RHO, "rho_s": RHO_S, "policies": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
