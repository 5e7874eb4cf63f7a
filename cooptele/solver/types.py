"""The solver's data types: the program, its settings, per-lane status and diagnostics."""

from __future__ import annotations

import enum

import jax
import numpy as np

from cooptele.struct import pytree_dataclass, static_field


class Status(enum.IntEnum):
    """Per-lane outcome (same values as ``cooptele.allocation.problem.Status``)."""

    CONVERGED = 0
    MAX_ITER = 1  # not optimal to tol, but A x = b and every cone met to infeasible_tol
    INFEASIBLE = 2  # the re-solve's x misses A x = b or a soft cone by more than infeasible_tol


@pytree_dataclass
class ConeProgram:
    """Dense data of one problem.

    Attributes:
      P: (n, n) positive semi-definite (only its symmetric part is used).
      q: (n,)
      A: (p, n) full row rank.
      b: (p,)
      G: (m, n), m = ConeDims.rows.
      h: (m,)
    """

    P: jax.Array
    q: jax.Array
    A: jax.Array
    b: jax.Array
    G: jax.Array
    h: jax.Array



def _power_of_two(name, v, optional=False):
    if v is None and optional:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1 or v & (v - 1):
        raise ValueError(f"Kernel.{name} must be a power of two >= 1{' or None' if optional else ''}, got {v}")
    return int(v)  # a numpy int (e.g. from a sweep) kept as a Python int: tile sizes are static


@pytree_dataclass
class Kernel:
    """The fused QP kernel's choices (static; pass by keyword).

    Attributes:
      lanes, warps: lanes per tile of the main phase (a power of two) and Triton warps per tile.
      elastic: the elastic phase in the kernel too (fastest on dims without blocks, on
        tiles of one lane: ``elastic_lanes=1, elastic_warps=1``; it compiles in about
        100 s per batch shape; with ``ConeDims.blocks`` the blocked elastic kernel does
        not compile in minutes).
      elastic_lanes, elastic_warps: the elastic kernel's tile (None: as lanes, warps).
      buffers: with straggler buffers, the first ``compact_after`` iterations of every
        lane run on the XLA path and the kernel finishes only the stragglers.
    """

    lanes: int = static_field(default=16)
    warps: int = static_field(default=4)
    elastic: bool = static_field(default=False)
    elastic_lanes: int | None = static_field(default=None)
    elastic_warps: int | None = static_field(default=None)
    buffers: bool = static_field(default=False)

    def __post_init__(self):
        for name in ("lanes", "warps", "elastic_lanes", "elastic_warps"):
            object.__setattr__(self, name, _power_of_two(name, getattr(self, name), name.startswith("elastic")))

    def elastic_tile(self) -> "Kernel":
        """The kernel of the elastic phase: its own tile where set."""
        return Kernel(lanes=self.lanes if self.elastic_lanes is None else self.elastic_lanes,
                      warps=self.warps if self.elastic_warps is None else self.elastic_warps, elastic=True)


@pytree_dataclass
class SolverSettings:
    """Static solver settings (hashable; pass by keyword). ``F64`` and ``F32`` are the
    defaults per precision; measurements behind them are in docs/performance.md.

    Attributes:
      iterations: interior-point iterations of the main phase at most (a lane stops once
        converged; without straggler buffers the loop ends when every lane has).
      tol: relative tolerance on dual residual, primal residual and gap (see ``_converged``).
      elastic: run the elastic phase (the re-solve) on lanes the main phase left
        unconverged and whose last iterate misses a cone by more than infeasible_tol.
      elastic_iterations: iterations of that phase.
      elastic_penalty: rho of rho/2 |A x - b|^2.
      soft_penalty: rho_s of rho_s/2 |v|^2, v the relaxation of the cones declared soft
        (``ConeDims.soft``) in the elastic phase; rho_s << rho puts A x = b first.
      infeasible_tol: the tolerance of the verdict. An unconverged main-phase iterate
        (which meets A x = b exactly) whose largest cone violation is within it is kept
        (MAX_ITER); an elastic solution that misses A x = b (|A x - b|_2) or a cone by
        more than it is INFEASIBLE. ``F32``: 3e-2, float32's primal accuracy at the
        allocation's scale (docs/modeling.md, "The verdict").
      kappa: complementarity relaxation s o z = kappa e of the gradient (smaller: closer
        to the exact, piecewise-smooth sensitivity; larger: smoother).
      relax_iterations: Newton steps from the solution to the relaxed point.
      warm_margin: a warm start shifts s = h - G x0 to at least this far inside the cone
        and sets z = warm_margin * s^{-1}.
      dual_tol: if set, the dual residual is tested at max(tol, dual_tol): near an SOC
        boundary the NT-scaled normal equations limit it to ~1e-9 (float64) while x and
        the gap keep converging.
      refine: one step of iterative refinement of each Newton solve of the main phase
        (always on in the elastic phase): keeps the dual residual falling when
        H = P + G^T W^-2 G becomes ill-conditioned near the solution.
      compact_after: with L >= 8 lanes, the main phase runs this many iterations on
        every lane; the lanes still unconverged (stragglers) are then gathered into
        buffers of ceil(compact_fraction * L) lanes that finish the remaining
        iterations, and the elastic phase runs on such buffers too, each stopping as
        soon as all its lanes are done. Per lane the arithmetic is that of the plain
        loop; only the work on converged lanes is saved. None picks by backend
        (:func:`compaction_start`): 5 on the CPU, where a buffer's iteration costs in
        proportion to its lanes, 3 on a GPU, where it is bound by kernel launches.
      compact_fraction: buffer size as a fraction of the lanes; 0 turns compaction off.
      certificate_tol: a main-phase lane stops as soon as its multipliers certify that
        the cones cannot be met with A x = b (Farkas: z in K, h^T z < 0,
        |G^T z|_inf <= certificate_tol (-h^T z), reduced problem); it then goes to the
        elastic phase. A false certificate costs a feasible lane its convergence (an
        elastic MAX_ITER result), never a wrong INFEASIBLE; on converging lanes the
        ratio stays two orders of magnitude above the default.
      elastic_certificate_tol: the same test in the elastic phase (whose problem is
        infeasible only if the cones alone are): kept tight.
      elastic_dual_tol: ``dual_tol`` of the elastic phase (None: the main phase's). In
        float32 the penalty makes the multipliers large (z ~ rho |A x - b|) and the
        Newton solve no longer lowers the relative dual residual once the gap is small;
        1e-2 in ``F32`` stops the lane there instead of iterating on a degrading iterate.
      kernel: None (the XLA path) or a :class:`Kernel`: the iterations of a program with
        linear cones only (a QP: the polyhedral allocation, its elastic phase) as one
        fused Pallas kernel per tile of lanes (:mod:`cooptele.solver.pallas_qp`; Triton
        on a GPU, Pallas' interpreter elsewhere, for tests only); each lane iterates
        until it is done. Programs with second-order cones always take the XLA path.
    """

    iterations: int = static_field(default=40)
    tol: float = static_field(default=1e-8)
    elastic: bool = static_field(default=True)
    elastic_iterations: int = static_field(default=40)
    elastic_penalty: float = static_field(default=1e6)
    soft_penalty: float = static_field(default=1e3)
    infeasible_tol: float = static_field(default=1e-3)
    kappa: float = static_field(default=1e-6)
    relax_iterations: int = static_field(default=10)
    warm_margin: float = static_field(default=0.1)
    refine: bool = static_field(default=True)
    dual_tol: float | None = static_field(default=None)
    step_fraction: float = static_field(default=0.99)
    compact_after: int | None = static_field(default=None)
    compact_fraction: float = static_field(default=0.125)
    certificate_tol: float = static_field(default=1e-3)
    elastic_certificate_tol: float = static_field(default=1e-6)
    elastic_dual_tol: float | None = static_field(default=None)
    kernel: Kernel | None = static_field(default=None)

    def __post_init__(self):
        if self.compact_after is not None and self.compact_after < 1:
            raise ValueError(f"SolverSettings.compact_after must be None or an int >= 1, got {self.compact_after}")
        if self.kernel is not None and not isinstance(self.kernel, Kernel):
            raise ValueError(f"SolverSettings.kernel must be None or a Kernel, got {self.kernel!r}")


F64 = SolverSettings()
F32 = SolverSettings(iterations=30, tol=1e-4, elastic_penalty=1e4, soft_penalty=1e2, infeasible_tol=3e-2, kappa=1e-4,
                     elastic_certificate_tol=1e-4, elastic_dual_tol=1e-2)


@pytree_dataclass
class SolverInfo:
    """Per-lane diagnostics (values, never exceptions).

    Attributes:
      status: int32, :class:`Status`.
      iterations: int32, interior-point steps taken (both phases).
      primal_res: |G x + s - h|_inf of the reduced problem at exit.
      dual_res: |reduced stationarity|_inf at exit.
      gap: s^T z.
      wrench_residual: |A x - b|_2.
      cone_violation: max(0, -min eigenvalue of h - G x) over the cones.
      z: (m,) cone multipliers (slack order of ConeDims).
      elastic: bool, x is the elastic phase's (re-solved), not the main phase's.
    """

    status: jax.Array
    iterations: jax.Array
    primal_res: jax.Array
    dual_res: jax.Array
    gap: jax.Array
    wrench_residual: jax.Array
    cone_violation: jax.Array
    z: jax.Array
    elastic: jax.Array
