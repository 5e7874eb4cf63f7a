"""The allocation (16) of one control step as a conic program, built from the constraint table.

Variables f = [f_1; ...; f_n] (object frame). Cost (15): 0.5 |f|^2 + eps |f - f_prev|^2,
i.e. P = (1 + 2 eps) I, q = -2 eps f_prev. Equality (14): G f = f_E with the grasp
matrix G = [I ... I; S(r_1) ... S(r_n)]. Slack rows, from
:data:`cooptele.allocation.constraints.TABLE` in its order: the linear rows of every
vehicle (vehicle-major), then its 4-dimensional cones, then its 3-dimensional ones.
"""

from __future__ import annotations

import jax.numpy as jnp

from cooptele import so3
from cooptele.allocation.constraints import TABLE, Limits, Vehicle
from cooptele.solver import ConeDims, ConeProgram

_KINDS = ("linear", "soc4", "soc3")


def allocation_dims(n: int = 3) -> ConeDims:
    """Cone sizes of :func:`allocation_program`; blocks: every row reads one vehicle's force;
    soft: the cones of the constraints the table marks ``soft`` (every vehicle's)."""
    per = {kind: [c for c in TABLE if c.cone == kind] for kind in _KINDS}
    lin_rows = sum(c.rows for c in per["linear"])
    blocks = tuple(i for i in range(n) for _ in range(lin_rows))
    blocks += tuple(i for i in range(n) for _ in per["soc4"]) + tuple(i for i in range(n) for _ in per["soc3"])
    # cone order: linear rows, then soc4, then soc3 cones; each kind vehicle-major, table order within
    order = [c for _ in range(n) for c in per["linear"] for _ in range(c.rows)]
    order += [c for kind in ("soc4", "soc3") for _ in range(n) for c in per[kind]]
    soft = tuple(j for j, c in enumerate(order) if c.soft)
    return ConeDims(n_lin=lin_rows * n, soc=(4,) * (len(per["soc4"]) * n) + (3,) * (len(per["soc3"]) * n),
                    blocks=blocks, soft=soft)


def wrench_map(r):
    """G of (14): (6, 3n) from vehicle positions r (n, 3)."""
    n = r.shape[0]
    top = jnp.tile(jnp.eye(3, dtype=r.dtype), (1, n))
    bottom = jnp.concatenate(list(so3.skew(r)), axis=1)
    return jnp.concatenate([top, bottom], axis=0)


def allocation_program(r, t, o, nrm, r_b, w, a, u, f_E, f_prev, eps, lim: Limits) -> ConeProgram:
    """ConeProgram of (16) for one step; per-vehicle arrays are (n, 3) in the object frame:
    joint positions r, contact tangent t, o = t x n and normal nrm, tool levers r_b,
    predicted vehicle loads w, cone axes a, lower-bound directions u; f_prev (n, 3)."""
    n = r.shape[0]
    dt = r.dtype
    blocks = {kind: [] for kind in _KINDS}  # (G rows (k, 3), h (k,), vehicle)
    for i in range(n):
        v = Vehicle(n=nrm[i], t=t[i], o=o[i], w=w[i], r_b=r_b[i], a=a[i], u=u[i])
        for c in TABLE:
            g, h = c.program(v, lim)
            blocks[c.cone].append((g, h, i))

    def place(g, i):
        return jnp.concatenate([jnp.zeros((g.shape[0], 3 * i), dt), g, jnp.zeros((g.shape[0], 3 * (n - i - 1)), dt)], 1)

    rows = [(place(g, i), h) for kind in _KINDS for g, h, i in blocks[kind]]
    return ConeProgram(
        P=(1.0 + 2.0 * eps) * jnp.eye(3 * n, dtype=dt),
        q=-2.0 * eps * f_prev.reshape(-1),
        A=wrench_map(r),
        b=f_E,
        G=jnp.concatenate([g for g, _ in rows], 0),
        h=jnp.concatenate([h for _, h in rows]),
    )


def program_arrays(grasp):
    """(r, t, o, n, r_b, a) of a Grasp, the per-vehicle geometry :func:`allocation_program` reads."""
    f = grasp.frame
    return grasp.r, f[:, :, 1], f[:, :, 0], f[:, :, 2], grasp.r_b, grasp.cone_axis


__all__ = ["allocation_dims", "allocation_program", "program_arrays", "wrench_map"]
