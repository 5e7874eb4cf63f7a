"""Small dense second-order-cone programs: a batched primal-dual interior-point solver.

Solves one problem (batch it with ``jax.vmap`` or use :func:`solve_batch`)::

    minimise  0.5 x^T P x + q^T x
    s.t.      A x = b                     (p rows)
              G x + s = h,  s in K        K = R+^{n_lin} x Q^{d_1} x ... x Q^{d_k}

with Q^d = {s in R^d : s_0 >= |s_{1:}|}. The cone sizes are static (``ConeDims``).

Algorithm (CVXOPT ``coneqp`` / ECOS style):

- **Equality elimination.** x = x_p + N a with A x_p = b and A N = 0
  (:class:`Elimination`, from :func:`eliminate` or supplied in closed form). The
  interior-point method then runs on a problem in ``a`` alone, with no
  equalities: its Newton system is (n - p) x (n - p), 3 x 3 for three vehicles.
- **Nesterov-Todd scaling.** For each cone, W with W z = W^{-1} s = lambda;
  for a second-order cone W = beta (2 v v^T - J), v = (wbar + e) / sqrt(2 (wbar_0 + 1)).
- **Mehrotra predictor-corrector** with sigma = (mu_aff / mu)^3 and a 0.99
  fraction-to-the-boundary step. A fixed number of iterations in ``lax.scan``;
  a lane freezes (``jnp.where``) once converged, so lanes stay in step.
- **Small dense linear algebra unrolled**: Cholesky and triangular solves are
  Python loops over static indices (no LAPACK call in the batched loop).
- **Infeasible equalities (elastic phase).** A lane that has not converged
  after ``iterations`` is re-solved keeping every cone constraint and meeting
  A x = b in least squares: minimise 0.5 x^T P x + q^T x + rho/2 |A x - b|^2
  (rho = ``elastic_penalty``), in coordinates x = x_p + N a + R y / sqrt(rho),
  R = A^+, so the penalty is |y|^2 / 2. Status INFEASIBLE when that solution leaves |A x - b| above
  ``infeasible_tol``; MAX_ITER otherwise.
- **Straggler buffers.** With many lanes, every lane runs ``compact_after``
  iterations; the unconverged ones are then gathered (argsort, fixed-size
  buffers, a while_loop over as many buffers as they fill) to finish the main
  phase, and again for the elastic phase, each buffer stopping once all its
  lanes are done. Converged lanes cost nothing more; the per-lane arithmetic is
  unchanged. A lane whose step is rejected there without convergence stops at
  once: it would recompute the same rejected step to the end.
- **One fused kernel for QPs on a GPU** (``SolverSettings.kernel="pallas"``): with
  linear cones only, the main-phase iterations (and with ``kernel_elastic`` the
  elastic ones) run as one Pallas kernel per tile of lanes
  (:mod:`cooptele.allocation.pallas_qp`), each lane until it is done; same
  method and tests.
- **Gradients by implicit differentiation** (``jax.custom_vjp``), never by
  unrolling: the backward pass linearises the KKT conditions with the
  complementarity relaxed to s o z = kappa e (``kappa`` a setting), at a point
  reached by ``relax_iterations`` Newton steps from the solution. Reverse mode
  only (grad, vjp, jacrev).

Modules: the cones (``ConeDims``, internal slack order, Jordan algebra, NT scaling,
step to the boundary) are in :mod:`cooptele.allocation.cones`; the equality
elimination in :mod:`cooptele.allocation.elimination`; the lane-last small dense
linear algebra in :mod:`cooptele.allocation.lanes`. This module holds the
interior-point iterations, the two phases, straggler buffers, implicit
differentiation and the entry points :func:`solve` / :func:`solve_batch`.

Convergence (relative, CVXOPT/ECOS style, in the reduced problem): dual and
primal residuals <= tol times the largest of their terms, and s^T z <= tol
(1 + |objective|). See ``_converged`` and ``SolverSettings.dual_tol``.

Performance notes: inside the solver every array has a trailing lane axis
(``solve_batch`` moves the batch there) and all reductions run over the major
axis or are unrolled, which XLA:CPU vectorises; SOC slack rows are stored
component-major per cone dimension. ``solve_batch(chunk=...)`` bounds the
working set of the first iterations (CPU cache): the program stays batch-major
and each chunk is moved to the lane axis inside the chunk loop (8 lanes, one
AVX-512 vector of float64, is fastest on a CPU); stragglers and the elastic
phase run on buffers gathered from it (see above).
"""

from __future__ import annotations

import enum
import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from cooptele.allocation import pallas_qp
from cooptele.allocation.cones import (
    ConeDims,
    _apply,
    _block_runs,
    _identity,
    _internal_dims,
    _jordan,
    _jordan_inv,
    _layout,
    _layout_internal,
    _ldiv,
    _max_step,
    _min_eig,
    _nt_scaling,
    _shift_identity,
    cone_violation,
    nt_scaling,
)
from cooptele.allocation.elimination import Elimination, _eliminate, eliminate, elimination_from_nullspace
from cooptele.allocation.lanes import (
    _WIDE_LANES,
    _BlockedG,
    _cgram,
    _chol,
    _chol_solve,
    _cmtv,
    _cmv,
    _gram,
    _lanes,
    _mm,
    _mtv,
    _mv,
    _spd_solve,
    _t,
    _unlanes,
    spd_solve,
)
from cooptele.struct import pytree_dataclass, static_field

# Public API (the solver's, and the cone and linear-algebra helpers it re-exports).
__all__ = ["F32", "F64", "ConeDims", "ConeProgram", "Elimination", "SolverInfo", "SolverSettings", "Status", "cone_violation",
           "compaction_start", "eliminate", "elimination_from_nullspace", "elastic_run_settings", "nt_scaling", "solve", "solve_batch", "spd_solve"]


class Status(enum.IntEnum):
    """Per-lane outcome (same values as ``cooptele.allocation.problem.Status``)."""

    CONVERGED = 0
    MAX_ITER = 1  # no phase met tol (or elastic phase found |A x - b| small)
    INFEASIBLE = 2  # A x = b met in least squares only; cones kept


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



@pytree_dataclass
class SolverSettings:
    """Static solver settings (hashable; pass by keyword). ``F64`` and ``F32`` are the
    defaults per precision; measurements behind them are in docs/performance.md.

    Attributes:
      iterations: interior-point iterations of the main phase (fixed, lax.scan).
      tol: relative tolerance on dual residual, primal residual and gap (see ``_converged``).
      elastic: run the elastic phase on lanes the main phase left unconverged.
      elastic_iterations: iterations of that phase.
      elastic_penalty: rho of rho/2 |A x - b|^2.
      infeasible_tol: |A x - b|_2 above which an elastic solution is INFEASIBLE.
      kappa: complementarity relaxation s o z = kappa e of the gradient (smaller: closer
        to the exact, piecewise-smooth sensitivity; larger: smoother).
      relax_iterations: Newton steps from the solution to the relaxed point.
      warm_margin: a warm start shifts s = h - G x0 to at least this far inside the cone
        and sets z = warm_margin * s^{-1}.
      cold_start: the main phase's start without x0: "particular", the warm start from
        x_p, the least-norm point of A x = b (for the allocation the closed-form
        pseudo-inverse force, no solve needed); "lstsq", CVXOPT's start (least squares
        with W = I, s and z shifted into K). The elastic phase always starts CVXOPT's way.
      dual_tol: if set, the dual residual is tested at max(tol, dual_tol): near an SOC
        boundary the NT-scaled normal equations limit it to ~1e-9 (float64) while x and
        the gap keep converging.
      refine: one step of iterative refinement of each Newton solve of the main phase
        (always on in the elastic phase): keeps the dual residual falling when
        H = P + G^T W^-2 G becomes ill-conditioned near the solution.
      refine_predictor: refine the affine (predictor) solve too, not only the corrector's
        (XLA path; the fused QP paths refine both). Needed in float32 (``F32``).
      backtrack: with second-order cones (XLA path), a step rejected because it rounds
        onto a cone's boundary (or overflows) is retried at these fractions of its length
        along the same direction (no new solve); the first strictly inside K is taken.
        Without it such a float32 lane stalls with the gap at 1e-3 .. 1e-2. QPs never
        take it.
      compact_after: with L >= 8 lanes, the main phase runs this many iterations on
        every lane; the lanes still unconverged (stragglers) are then gathered into
        buffers of ceil(compact_fraction * L) lanes that finish the remaining
        iterations, and the elastic phase runs on such buffers too, each stopping as
        soon as all its lanes are done. Per lane the arithmetic is that of the plain
        loop; only the work on converged lanes is saved. None picks by backend
        (:func:`compaction_start`): 5 on the CPU, where a buffer's iteration costs in
        proportion to its lanes, 3 on a GPU, where it is bound by kernel launches.
      compact_fraction: buffer size as a fraction of the lanes; 0 turns compaction off.
      fused_linear: with linear cones only (a QP), iterate with the stacked row
        reductions of ``_run_lin`` (6 reductions per iteration instead of about 25).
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
      kernel: "pallas" runs the iterations of a program with linear cones only (a QP:
        the polyhedral allocation, its elastic phase) as one fused Pallas kernel per tile
        of ``kernel_lanes`` lanes (:mod:`cooptele.allocation.pallas_qp`; Triton on a
        GPU, Pallas' interpreter elsewhere, for tests only); each lane iterates until it
        is done. Programs with second-order cones always use "xla".
      kernel_lanes, kernel_warps: lanes per kernel tile (a power of two) and Triton warps
        per tile.
      kernel_elastic: with kernel="pallas", the elastic phase in the kernel too (fastest
        on dims without blocks, on tiles of one lane: ``kernel_elastic_lanes=1,
        kernel_elastic_warps=1``; it compiles in about 100 s per batch shape, and the
        blocked elastic kernel, with ``ConeDims.blocks``, does not compile in minutes).
      kernel_elastic_lanes, kernel_elastic_warps: the elastic kernel's tile (None: as
        kernel_lanes, kernel_warps).
      kernel_buffers: with kernel="pallas" and straggler buffers, the first
        ``compact_after`` iterations of every lane run on the XLA path and the kernel
        finishes only the stragglers, in the buffers.
    """

    iterations: int = static_field(default=20)
    tol: float = static_field(default=1e-8)
    elastic: bool = static_field(default=True)
    elastic_iterations: int = static_field(default=40)
    elastic_penalty: float = static_field(default=1e6)
    infeasible_tol: float = static_field(default=1e-3)
    kappa: float = static_field(default=1e-6)
    relax_iterations: int = static_field(default=10)
    warm_margin: float = static_field(default=0.1)
    refine: bool = static_field(default=True)
    dual_tol: float | None = static_field(default=None)
    step_fraction: float = static_field(default=0.99)
    compact_after: int | None = static_field(default=None)
    compact_fraction: float = static_field(default=0.125)
    fused_linear: bool = static_field(default=False)
    certificate_tol: float = static_field(default=1e-3)
    elastic_certificate_tol: float = static_field(default=1e-6)
    elastic_dual_tol: float | None = static_field(default=None)
    kernel: str = static_field(default="xla")
    kernel_lanes: int = static_field(default=16)
    kernel_warps: int = static_field(default=4)
    kernel_elastic: bool = static_field(default=False)
    kernel_elastic_lanes: int | None = static_field(default=None)
    kernel_elastic_warps: int | None = static_field(default=None)
    kernel_buffers: bool = static_field(default=False)
    cold_start: str = static_field(default="particular")
    refine_predictor: bool = static_field(default=False)
    backtrack: tuple[float, ...] = static_field(default=(0.5, 0.1))

    def __post_init__(self):
        if self.cold_start not in ("particular", "lstsq"):
            raise ValueError(f"SolverSettings.cold_start must be 'particular' or 'lstsq', got {self.cold_start!r}")
        if not all(0.0 < f < 1.0 for f in self.backtrack):
            raise ValueError(f"SolverSettings.backtrack must hold step fractions in (0, 1), got {self.backtrack!r}")
        if self.compact_after is not None and self.compact_after < 1:
            raise ValueError(f"SolverSettings.compact_after must be None or an int >= 1, got {self.compact_after}")
        if self.kernel not in ("xla", "pallas"):
            raise ValueError(f"SolverSettings.kernel must be 'xla' or 'pallas', got {self.kernel!r}")
        for name in ("kernel_lanes", "kernel_warps", "kernel_elastic_lanes", "kernel_elastic_warps"):
            v = getattr(self, name)
            if v is None and name.startswith("kernel_elastic"):
                continue
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1 or v & (v - 1):
                what = "a power of two >= 1" + (" or None" if name.startswith("kernel_elastic") else "")
                raise ValueError(f"SolverSettings.{name} must be {what}, got {v}")
            object.__setattr__(self, name, int(v))  # a numpy int (e.g. from a sweep) kept as a Python int: tile sizes are static


F64 = SolverSettings()
F32 = SolverSettings(iterations=20, tol=1e-4, elastic_penalty=1e4, infeasible_tol=1e-2, kappa=1e-4, elastic_certificate_tol=1e-4,
                     refine_predictor=True, elastic_dual_tol=1e-2)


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
    """

    status: jax.Array
    iterations: jax.Array
    primal_res: jax.Array
    dual_res: jax.Array
    gap: jax.Array
    wrench_residual: jax.Array
    cone_violation: jax.Array
    z: jax.Array



# ---------------------------------------------------------------------------
# Conventions: every per-problem array carries a TRAILING lane axis L (see
# cooptele.allocation.lanes); `solve` uses L = 1, `solve_batch` moves the batch axis last.


# ---------------------------------------------------------------------------
# The interior-point method on a reduced problem without equalities.


@pytree_dataclass
class _Core:
    """minimise 0.5 a^T P a + q^T a  s.t.  G a + s = h, s in K (internal order), lane-last.

    G is stored column-major, (m, M, L); c0 (L,) is the objective's constant (at x_p)."""

    P: jax.Array
    q: jax.Array
    G: jax.Array
    h: jax.Array
    c0: jax.Array


@pytree_dataclass
class _Iterate:
    a: jax.Array  # (m, L)
    s: jax.Array  # (M, L)
    z: jax.Array  # (M, L)
    done: jax.Array  # (L,) bool: the lane stopped (converged, or cert)
    steps: jax.Array  # (L,) int32
    cert: jax.Array  # (L,) bool: stopped unconverged (a certificate of primal infeasibility, or stalled)


def _amax(v):
    return jnp.max(jnp.abs(v), axis=0)


def _residuals(core: _Core, it: _Iterate):
    Pa, Gz, Ga = _mv(core.P, it.a), _cmtv(core.G, it.z), _cmv(core.G, it.a)
    rx = Pa + core.q + Gz
    rz = Ga + it.s - core.h
    gap = jnp.sum(it.s * it.z, axis=0)
    return rx, rz, gap, (Pa, Gz, Ga)


def _converged(core, it, rx, rz, gap, terms, tol, loose=False, dual_tol=None):
    """Residuals and gap relative to the size of their terms, each <= tol.

    dual: |P a + q + G^T z| <= tol (1 + max(|P a|, |q|, |G^T z|)); primal likewise
    with (|G a|, |s|, |h|); gap: s^T z <= tol (1 + |reduced objective|). loose: the
    gap relative to the objective of the original problem (constant at x_p included),
    accepted only for a lane whose next step hits the rounding limit of the cone."""
    Pa, Gz, Ga = terms
    pobj = jnp.sum(it.a * (0.5 * Pa + core.q), axis=0) + (core.c0 if loose else 0.0)
    big_d = jnp.maximum(jnp.maximum(_amax(Pa), _amax(core.q)), _amax(Gz))
    big_p = jnp.maximum(jnp.maximum(_amax(Ga), _amax(it.s)), _amax(core.h))
    dtol = tol if dual_tol is None else max(tol, dual_tol)
    return (_amax(rx) <= dtol * (1.0 + big_d)) & (_amax(rz) <= tol * (1.0 + big_p)) & (gap <= tol * (1.0 + jnp.abs(pobj)))


def _certified(Gz, hz, settings):
    """Per lane: z certifies that no a meets G a + s = h, s in K (Farkas): z in K (kept by
    the iterations), h^T z < 0 and |G^T z|_inf <= certificate_tol (-h^T z). Scale-free."""
    return (hz < 0) & (_amax(Gz) <= settings.certificate_tol * -hz)


def _stop_if_certified(it, cert):
    """Stop (freeze) a running lane that carries a certificate of infeasibility."""
    new = cert & ~it.done
    return it.replace(done=it.done | new, cert=it.cert | new)


def _stop_if_stalled(it, stalled):
    """Stop (freeze, unconverged) a lane whose step was rejected and that is not converged:
    its iterate is unchanged, so every later iteration of the same loop would compute and
    reject the same step. Stopping it changes no output; only its buffer (a while_loop) or
    kernel tile can exit sooner. Not in the fixed-count scans before compaction: there
    the lane goes on in a straggler buffer, a differently compiled loop whose round-off
    can accept the step."""
    return it.replace(done=it.done | stalled, cert=it.cert | stalled)


def _inside(v, lay):
    """Per lane: v strictly inside K and finite."""
    return jnp.all(_min_eig(v, lay) > 0, axis=0) & jnp.all(jnp.isfinite(v), axis=0)


def _newton(core, s, z, lay):
    """Scaling, lambda, scaled constraint matrix W^-1 G and factored H = P + G^T W^-2 G."""
    scal = _nt_scaling(s, z, lay)
    lam = _apply(scal, z, lay, False)
    Gs = _apply(scal, core.G, lay, True)
    fac = _chol(core.P + _cgram(Gs))
    return scal, lam, Gs, fac


def _direction(core, scal, Gs, fac, rx, rz, c, lay, refine=False):
    """Solve the scaled Newton system with lam o (dz~ + ds~) = lam o c.

    refine: one step of iterative refinement on P da + Gs^T (Gs da + t) = -rx
    (for the elastic phase, whose H is badly conditioned)."""
    t = _apply(scal, rz, lay, True) + c
    rhs = -rx - _cmtv(Gs, t)
    da = _chol_solve(fac, rhs)
    if refine:
        da = da + _chol_solve(fac, rhs - _mv(core.P, da) - _cmtv(Gs, _cmv(Gs, da)))
    dz_t = _cmv(Gs, da) + t
    ds_t = c - dz_t
    return da, ds_t, dz_t


def _ipm_step(core, it, lay, degree, settings, kappa=None, refine=False):
    """One Mehrotra predictor-corrector step; with kappa, one Newton step to s o z = kappa e."""
    rx, rz, _, _ = _residuals(core, it)
    scal, lam, Gs, fac = _newton(core, it.s, it.z, lay)
    e = _identity(lay, it.s.dtype)
    if kappa is None:
        mu = jnp.sum(lam * lam, axis=0) / degree
        da, ds_t, dz_t = _direction(core, scal, Gs, fac, rx, rz, -lam, lay, refine and settings.refine_predictor)
        alpha = jnp.minimum(1.0, jnp.minimum(_max_step(lam, ds_t, lay), _max_step(lam, dz_t, lay)))
        mu_aff = jnp.sum((lam + alpha * ds_t) * (lam + alpha * dz_t), axis=0) / degree
        sigma = jnp.clip(mu_aff / mu, 0.0, 1.0) ** 3
        rc = -_jordan(lam, lam, lay) - _jordan(ds_t, dz_t, lay) + e * (sigma * mu)
    else:
        rc = -_jordan(lam, lam, lay) + kappa * e
    c = _ldiv(lam, rc, lay)
    da, ds_t, dz_t = _direction(core, scal, Gs, fac, rx, rz, c, lay, refine)
    tmax = jnp.minimum(_max_step(lam, ds_t, lay), _max_step(lam, dz_t, lay))
    alpha = jnp.minimum(1.0, settings.step_fraction * tmax)
    return _Iterate(
        a=it.a + alpha * da,
        s=it.s + alpha * _apply(scal, ds_t, lay, False),
        z=it.z + alpha * _apply(scal, dz_t, lay, True),
        done=it.done,
        steps=it.steps + 1,
        cert=it.cert,
    )


# ---------------------------------------------------------------------------
# Linear cones only (K = R+^M: a QP after elimination): the same Mehrotra
# predictor-corrector with every reduction over the M rows STACKED into one
# reduce per pass. XLA:CPU fuses no producer into a reduction (each costs two or
# three kernels of its own) and a GPU launches each; so one iteration does six
# reductions instead of about twenty-five. For R+ the Nesterov-Todd direction is
# the plain primal-dual one (W = diag(sqrt(s / z))), here in unscaled form with
# D = diag(z / s): H = P + G^T D G, rhs = -r_x - G^T (D r_z + r_c / s),
# ds = -(r_z + G da), dz = -D ds + r_c / s.


def _lin_sums(core, a, s, z):
    """Residuals, H, convergence terms and G^T(...) of one pass over the rows."""
    Gc, k = core.G, core.G.shape[0]
    Ga = functools.reduce(jnp.add, [Gc[j] * a[j] for j in range(k)])
    rz = Ga + s - core.h
    isv = 1.0 / s
    d = z * isv
    t_aff = d * rz - z  # D r_z + r_c / s with the affine r_c = -s o z
    pairs = [(i, j) for i in range(k) for j in range(i + 1)]
    terms = ([Gc[j] * z for j in range(k)] + [Gc[i] * Gc[j] * d for i, j in pairs] + [s * z]
             + [Gc[j] * t_aff for j in range(k)] + [Gc[j] * isv for j in range(k)])
    S = jnp.sum(jnp.stack(terms, axis=1), axis=0)  # rows major: XLA:CPU vectorises a major-axis reduce
    big = jnp.max(jnp.abs(jnp.stack([rz, Ga, s], axis=1)), axis=0)
    Gz, Hl, gap, Gt, Gis = S[:k], S[k : k + len(pairs)], S[k + len(pairs)], S[-2 * k : -k], S[-k:]
    H = [[None] * k for _ in range(k)]
    for n, (i, j) in enumerate(pairs):
        H[i][j] = H[j][i] = core.P[i, j] + Hl[n]
    Pa = _mv(core.P, a)
    rx = Pa + core.q + Gz
    return dict(Ga=Ga, rz=rz, isv=isv, d=d, H=jnp.stack([jnp.stack(r) for r in H]), gap=gap, Gt=Gt, Gis=Gis,
                rx=rx, Pa=Pa, Gz=Gz, amax_rz=big[0], amax_Ga=big[1], amax_s=big[2])


def _lin_converged(core, a, st, tol, amax_h, loose=False, dual_tol=None):
    """_converged from the stacked sums (same tests, same terms)."""
    pobj = jnp.sum(a * (0.5 * st["Pa"] + core.q), axis=0) + (core.c0 if loose else 0.0)
    big_d = jnp.maximum(jnp.maximum(_amax(st["Pa"]), _amax(core.q)), _amax(st["Gz"]))
    big_p = jnp.maximum(jnp.maximum(st["amax_Ga"], st["amax_s"]), amax_h)
    dtol = tol if dual_tol is None else max(tol, dual_tol)
    return ((_amax(st["rx"]) <= dtol * (1.0 + big_d)) & (st["amax_rz"] <= tol * (1.0 + big_p))
            & (st["gap"] <= tol * (1.0 + jnp.abs(pobj))))


def _lin_step(core, a, s, z, st, degree, settings, refine):
    """One predictor-corrector step from the sums of _lin_sums; returns (a, s, z)."""
    Gc, k = core.G, core.G.shape[0]
    rz, isv, d = st["rz"], st["isv"], st["d"]
    izv = 1.0 / z
    fac = _chol(st["H"])
    mu = st["gap"] / degree
    rhs_aff = -st["rx"] - st["Gt"]

    def solve(rhs):
        da = _chol_solve(fac, rhs)
        if refine:  # one step of iterative refinement: r = rhs - H da (one more reduce)
            Gda = functools.reduce(jnp.add, [Gc[j] * da[j] for j in range(k)])
            u = d * Gda
            r = rhs - _mv(core.P, da) - jnp.sum(jnp.stack([Gc[j] * u for j in range(k)], axis=1), axis=0)
            da = da + _chol_solve(fac, r)
        Gda = functools.reduce(jnp.add, [Gc[j] * da[j] for j in range(k)])
        return da, -(rz + Gda)

    def max_step(ds, dz):  # largest t with s + t ds, z + t dz >= 0: 1 / max(-ds / s, -dz / z)
        t = jnp.max(jnp.maximum(-ds * isv, -dz * izv), axis=0)
        return jnp.where(t > 0, 1.0 / jnp.where(t > 0, t, 1.0), jnp.inf)

    da, ds_a = solve(rhs_aff)
    dz_a = -d * ds_a - z
    alpha = jnp.minimum(1.0, max_step(ds_a, dz_a))
    dsdz = ds_a * dz_a * isv
    S2 = jnp.sum(jnp.stack([(s + alpha * ds_a) * (z + alpha * dz_a)] + [Gc[j] * dsdz for j in range(k)], axis=1), axis=0)
    sigma = jnp.clip(S2[0] / degree / mu, 0.0, 1.0) ** 3
    smu = sigma * mu
    # corrector: r_c = -s o z - ds_a o dz_a + sigma mu e
    da, ds = solve(rhs_aff + S2[1:] - smu * st["Gis"])
    dz = -d * ds - z - dsdz + smu * isv
    alpha = jnp.minimum(1.0, settings.step_fraction * max_step(ds, dz))
    return a + alpha * da, s + alpha * ds, z + alpha * dz


def _run_lin(core, it, degree, settings, n_iter, refine, early_exit):
    """_run for linear cones only (see above); same freezing, rejection and tests."""
    amax_h = _amax(core.h)
    conv = lambda a, st, loose=False: _lin_converged(core, a, st, settings.tol, amax_h, loose, settings.dual_tol)  # noqa: E731

    def body(it):
        st = _lin_sums(core, it.a, it.s, it.z)
        it = it.replace(done=it.done | conv(it.a, st))
        it = _stop_if_certified(it, _certified(st["Gz"], jnp.sum(core.h * it.z, axis=0), settings))
        a, s, z = _lin_step(core, it.a, it.s, it.z, st, degree, settings, refine)
        low = jnp.minimum(jnp.min(s, axis=0), jnp.min(z, axis=0))
        ok = (low > 0) & jnp.isfinite(jnp.sum(s + z, axis=0) + jnp.sum(a, axis=0))
        keep = it.done | ~ok
        pick = lambda n, o: jnp.where(keep, o, n)  # noqa: E731
        loose = ~ok & conv(it.a, st, loose=True)
        new = _Iterate(a=pick(a, it.a), s=pick(s, it.s), z=pick(z, it.z), done=it.done | loose, cert=it.cert,
                       steps=jnp.where(keep, it.steps, it.steps + 1))
        return _stop_if_stalled(new, ~it.done & ~ok & ~loose) if early_exit else new

    if early_exit:
        _, it = lax.while_loop(lambda c: (c[0] < n_iter) & ~jnp.all(c[1].done), lambda c: (c[0] + 1, body(c[1])), (0, it))
    else:
        it, _ = lax.scan(lambda c, _: (body(c), None), it, None, length=n_iter)
    st = _lin_sums(core, it.a, it.s, it.z)
    it = it.replace(done=it.done | conv(it.a, st))
    return it, (st["rx"], st["rz"], st["gap"])


def _backtrack(it, new, ok, lay, factors):
    """Where the step to ``new`` is rejected (ok False: it rounds onto a cone's boundary or
    overflows), try the shorter steps it + f (new - it), f in ``factors`` in turn, and take
    the first that lies strictly inside K; (new, ok) updated. Same direction, no new solve.
    Skipped (lax.cond) when no running lane was rejected, the common case."""
    if not factors:
        return new, ok

    def retry(c):
        new, ok = c
        for f in factors:
            cand = new.replace(a=it.a + f * (new.a - it.a), s=it.s + f * (new.s - it.s), z=it.z + f * (new.z - it.z))
            ok_c = _inside(cand.s, lay) & _inside(cand.z, lay) & jnp.all(jnp.isfinite(cand.a), axis=0)
            take = ~ok & ok_c
            new = jax.tree.map(lambda c, n: jnp.where(take, c, n), cand, new)
            ok = ok | ok_c
        return new, ok

    return lax.cond(jnp.any(~ok & ~it.done), retry, lambda c: c, (new, ok))


def _run(core, it, lay, degree, settings, n_iter, kappa=None, refine=False, early_exit=False):
    """n_iter steps in lax.scan; a lane freezes (jnp.where) once converged.

    With kappa: Newton steps towards the relaxed point, no convergence test.
    early_exit: a while_loop that also stops once every lane is done (for
    compacted buffers, outside vmap; same per-lane arithmetic)."""

    dense = not isinstance(core.G, _BlockedG)
    if kappa is None and pallas_qp.supported(settings, lay):
        if dense:
            G, blk = core.G, {}
        else:  # linear rows sorted by block: one run per block, in block order
            assert [b for _, _, b in core.G.runs] == list(range(core.G.nb)), core.G.runs
            G, blk = core.G.Gx, dict(basis=core.G.T, runs=tuple((a, e) for a, e, _ in core.G.runs))
        out = pallas_qp.run(
            core.P, core.q, core.c0, G, core.h, it.a, it.s, it.z, it.done, it.steps, it.cert, degree=degree,
            n_iter=n_iter, tol=settings.tol, dual_tol=settings.dual_tol, step_fraction=settings.step_fraction,
            refine=refine, cert_tol=settings.certificate_tol, lanes=settings.kernel_lanes, warps=settings.kernel_warps,
            **blk)
        a, s, z, done, steps, cert, rx, rz, gap = out
        # The kernel returns max |r_x|, max |r_z| per lane; as (1, L) rows they read as the residuals.
        return _Iterate(a=a, s=s, z=z, done=done, steps=steps, cert=cert), (rx[None], rz[None], gap)
    if kappa is None and dense and not lay[2] and settings.fused_linear:
        return _run_lin(core, it, degree, settings, n_iter, refine, early_exit)

    def body(it):
        if kappa is None:
            rx, rz, gap, terms = _residuals(core, it)
            it = it.replace(done=it.done | _converged(core, it, rx, rz, gap, terms, settings.tol, dual_tol=settings.dual_tol))
            it = _stop_if_certified(it, _certified(terms[1], jnp.sum(core.h * it.z, axis=0), settings))
        new = _ipm_step(core, it, lay, degree, settings, kappa, refine)
        # A step that rounds onto the cone boundary (or overflows) is rejected; such
        # a lane is accepted if it meets tol with the gap relative to the full objective.
        ok = _inside(new.s, lay) & _inside(new.z, lay) & jnp.all(jnp.isfinite(new.a), axis=0)
        if kappa is None and lay[2]:
            new, ok = _backtrack(it, new, ok, lay, settings.backtrack)
        keep = it.done | ~ok
        new = jax.tree.map(lambda n, o: jnp.where(keep, o, n), new, it)
        if kappa is None:
            loose = ~ok & _converged(core, it, rx, rz, gap, terms, settings.tol, loose=True, dual_tol=settings.dual_tol)
            new = new.replace(done=new.done | loose)
            if early_exit:
                new = _stop_if_stalled(new, ~it.done & ~ok & ~loose)
        return new

    if early_exit and kappa is None:
        _, it = lax.while_loop(lambda c: (c[0] < n_iter) & ~jnp.all(c[1].done), lambda c: (c[0] + 1, body(c[1])), (0, it))
    else:
        it, _ = lax.scan(lambda c, _: (body(c), None), it, None, length=n_iter)
    rx, rz, gap, terms = _residuals(core, it)
    it = it.replace(done=it.done | _converged(core, it, rx, rz, gap, terms, settings.tol, dual_tol=settings.dual_tol))
    return it, (rx, rz, gap)


_COMPACT_MIN_LANES = 8
# The elastic phase (3 + 6 unknowns) runs in buffers of at least this many lanes, so
# that its small linear algebra is unrolled (see _unrolled).
_ELASTIC_MIN_BUFFER = _WIDE_LANES


def _capacity(L, settings):
    """Lanes per straggler buffer, or 0 when compaction is off for L lanes."""
    if settings.compact_fraction <= 0 or L < _COMPACT_MIN_LANES:
        return 0
    return max(1, int(np.ceil(settings.compact_fraction * L)))


def _on_lanes(fn, const, state, need, capacity, const_lanes_first=None):
    """``state`` with fn applied to the lanes where ``need`` (L,) holds, ``capacity`` lanes at a time.

    fn(const_sub, state_sub, active) -> state_sub maps lane-last trees of
    ``capacity`` lanes (``const`` is read only, ``state`` is updated); active
    (capacity,) marks the slots holding a needed lane (the others hold copies of
    some lane and are discarded). Rounds run in a while_loop, as many as the
    needed lanes fill: none when no lane needs it. const_lanes_first: a tree with the
    lanes on its leading axis, gathered likewise and passed as (const_sub, its_sub)."""
    L = need.shape[0]
    n = jnp.sum(need.astype(jnp.int32))
    order = jnp.argsort(~need, stable=True).astype(jnp.int32)  # needed lanes first, in lane order
    rounds_max = -(-L // capacity)
    order = jnp.concatenate([order, jnp.full(rounds_max * capacity - L, L, jnp.int32)])
    slot = jnp.arange(capacity, dtype=jnp.int32)

    def one_round(r, st):
        idx = lax.dynamic_slice(order, (r * capacity,), (capacity,))
        active = r * capacity + slot < n
        src = jnp.minimum(idx, L - 1)
        take = lambda t: jax.tree.map(lambda a: jnp.take(a, src, axis=-1), t)  # noqa: E731
        c = take(const)
        if const_lanes_first is not None:
            c = (c, jax.tree.map(lambda a: jnp.take(a, src, axis=0), const_lanes_first))
        new = fn(c, take(st), active)
        dst = jnp.where(active, idx, L)  # inactive slots are dropped
        return jax.tree.map(lambda a, b: a.at[..., dst].set(b, mode="drop"), st, new)

    return lax.fori_loop(0, (n + capacity - 1) // capacity, one_round, state)


def _start(a, s, z):
    L = a.shape[-1]
    return _Iterate(a=a, s=s, z=z, done=jnp.zeros(L, bool), steps=jnp.zeros(L, jnp.int32), cert=jnp.zeros(L, bool))


def _cold_start(core, lay):
    """CVXOPT's start: least squares with W = I, then shift s and z into K."""
    a = _spd_solve(core.P + _cgram(core.G), -core.q + _cmtv(core.G, core.h))
    s = core.h - _cmv(core.G, a)
    z = -s
    ts = -jnp.min(_min_eig(s, lay), axis=0)
    tz = -jnp.min(_min_eig(z, lay), axis=0)
    s = jnp.where(ts >= 0, _shift_identity(s, 1.0 + ts, lay), s)
    z = jnp.where(tz >= 0, _shift_identity(z, 1.0 + tz, lay), z)
    return _start(a, s, z)


def _warm_start(core, a0, lay, margin):
    """s = h - G a0 pushed at least ``margin`` inside K; z = margin * s^{-1} (centred, mu = margin)."""
    s = core.h - _cmv(core.G, a0)
    t = margin - jnp.min(_min_eig(s, lay), axis=0)
    s = jnp.where(t > 0, _shift_identity(s, t, lay), s)
    return _start(a0, s, margin * _jordan_inv(s, lay))


def _coords(N, v):
    """(N^T N)^{-1} N^T v: coordinates of v in the basis N."""
    return _spd_solve(_gram(N), _mtv(N, v))


def _objective(prog, x):
    return jnp.sum(x * (0.5 * _mv(prog.P, x) + prog.q), axis=0)


def _reduced(prog: ConeProgram, elim: Elimination) -> _Core:
    N, xp = elim.N, elim.x_p
    return _Core(
        c0=_objective(prog, xp),
        P=_mm(_t(N), _mm(prog.P, N)),
        q=_mtv(N, _mv(prog.P, xp) + prog.q),
        G=_t(_mm(prog.G, N)),
        h=prog.h - _mv(prog.G, xp),
    )


def _elastic_basis(elim: Elimination, rho):
    """T = [N, R / sqrt(rho)]: x = x_p + T (a, y'), A x - b = y' / sqrt(rho)."""
    return jnp.concatenate([elim.N, elim.R / float(np.sqrt(rho))], axis=1)


def _elastic(prog: ConeProgram, elim: Elimination, rho, dims: ConeDims | None = None) -> _Core:
    """The reduced elastic problem: rho/2 |A x - b|^2 = 0.5 |y'|^2.

    dims (internal) with blocks: G is kept as a :class:`_BlockedG` (x-space nonzeros
    and the basis T) instead of the dense (n, M) G T; same problem, less row work."""
    T = _elastic_basis(elim, rho)
    nz, p = elim.N.shape[1], elim.R.shape[1]
    pen = np.diag(np.concatenate([np.zeros(nz), np.ones(p)]))[:, :, None]
    if dims is not None and dims.blocks:
        runs, nb = _block_runs(dims)
        n = prog.G.shape[1]
        if n % nb:
            raise ValueError(f"ConeDims.blocks: {nb} blocks do not divide the {n} variables")
        kb = n // nb
        Gx = jnp.concatenate([prog.G[a:e, b * kb : (b + 1) * kb] for a, e, b in runs], axis=0)  # (M, kb, L)
        G = _BlockedG(Gx=_t(Gx), T=T, runs=runs, nb=nb)
    else:
        G = _t(_mm(prog.G, T))
    return _Core(
        c0=_objective(prog, elim.x_p),
        P=_mm(_t(T), _mm(prog.P, T)) + jnp.asarray(pen, prog.q.dtype),
        q=_mtv(T, _mv(prog.P, elim.x_p) + prog.q),
        G=G,
        h=prog.h - _mv(prog.G, elim.x_p),
    )


@pytree_dataclass
class _Solution:
    """Forward result, lane-last, internal slack order; elastic is 0.0 / 1.0."""

    x: jax.Array
    s: jax.Array
    z: jax.Array
    elastic: jax.Array
    status: jax.Array
    steps: jax.Array
    primal_res: jax.Array
    dual_res: jax.Array
    gap: jax.Array


def _map_chunks(fn, tree, chunk, lanes_first=False):
    """fn over ``chunk``-lane slices of a lane-last tree (lax.map); L a multiple of chunk.

    lanes_first: ``tree`` has the lanes on its LEADING axis (batch-major data); each
    slice reaches fn batch-major (fn moves it to lane-last, in cache) and no
    transposes of the inputs run outside. The outputs are lane-last either way."""
    L = jax.tree.leaves(tree)[0].shape[0 if lanes_first else -1]
    nc = L // chunk
    if lanes_first:
        to = lambda a: a.reshape((nc, chunk) + a.shape[1:])  # noqa: E731
    else:
        to = lambda a: jnp.moveaxis(a.reshape(a.shape[:-1] + (nc, chunk)), -2, 0)  # noqa: E731
    back = lambda a: jnp.moveaxis(a, 0, -2).reshape(a.shape[1:-1] + (L,))  # noqa: E731
    return jax.tree.map(back, lax.map(fn, jax.tree.map(to, tree)))


def compaction_start(settings, backend=None):
    """The iterations every lane runs before stragglers go to buffers (SolverSettings.compact_after;
    None: 5 on the CPU, 3 on an accelerator; backend: default jax.default_backend(), read at trace time)."""
    if settings.compact_after is not None:
        return settings.compact_after
    return 5 if (backend or jax.default_backend()) == "cpu" else 3


def _phase1(prog, elim, x0, lay, degree, settings, chunk=None, cap=0, prep=None):
    """Main phase; returns (solution, elimination). chunk: the first ``compact_after``
    iterations run ``chunk`` lanes at a time (cache); cap: lanes per straggler buffer
    (0: no buffers). prep: (prog, elim, x0) of a batch-major chunk -> lane-last,
    prepared program and elimination (see _forward); then the data are batch-major."""
    kernel = pallas_qp.supported(settings, lay)
    if kernel and not settings.kernel_buffers:
        cap = 0  # each lane of the kernel iterates until done: no straggler buffers
    k0 = min(compaction_start(settings), settings.iterations) if cap else settings.iterations
    # kernel_buffers: the first k0 iterations of every lane on the XLA path, the kernel on the buffers
    head_settings = settings.replace(kernel="xla") if kernel and k0 < settings.iterations else settings

    def head(t):
        p, e, x = t if prep is None else prep(*t)
        core = _reduced(p, e)
        if x is None and settings.cold_start == "lstsq":  # CVXOPT's start
            it = _cold_start(core, lay)
        elif x is None:  # a = 0: x = x_p, the least-norm point of A x = b
            it = _warm_start(core, jnp.zeros_like(core.q), lay, settings.warm_margin)
        else:
            it = _warm_start(core, _coords(e.N, x - e.x_p), lay, settings.warm_margin)
        it, (rx, rz, gap) = _run(core, it, lay, degree, head_settings, k0, refine=settings.refine)
        return core, e, (it, _amax(rz), _amax(rx), gap)

    if chunk:
        core, elim, state = _map_chunks(head, (prog, elim, x0), chunk, lanes_first=prep is not None)
    else:
        core, elim, state = head((prog, elim, x0))
    if k0 < settings.iterations:

        def finish(c, st, active):
            i, (rx, rz, gap) = _run(c, st[0].replace(done=st[0].done | ~active), lay, degree, settings,
                                    settings.iterations - k0, refine=settings.refine, early_exit=True)
            return i, _amax(rz), _amax(rx), gap

        state = _on_lanes(finish, core, state, ~state[0].done, cap)
    it, primal_res, dual_res, gap = state
    sol = _Solution(
        x=elim.x_p + _mv(elim.N, it.a),
        s=it.s,
        z=it.z,
        elastic=jnp.zeros_like(gap),
        status=jnp.where(it.done & ~it.cert, Status.CONVERGED, Status.MAX_ITER).astype(jnp.int32),
        steps=it.steps,
        primal_res=primal_res,
        dual_res=dual_res,
        gap=gap,
    )
    return sol, elim


def elastic_run_settings(settings):
    """The settings the elastic phase's iterations run under, derived from the solve's.

    The certificate test at ``elastic_certificate_tol``, the dual test at
    ``elastic_dual_tol`` (when set), and the XLA path unless ``kernel_elastic`` (then
    the kernel's tile is ``kernel_elastic_lanes`` x ``kernel_elastic_warps``, where set).
    Experiment scripts that run the elastic iterations alone use this too."""
    dual = settings.dual_tol if settings.elastic_dual_tol is None else settings.elastic_dual_tol
    run_st = settings.replace(certificate_tol=settings.elastic_certificate_tol, dual_tol=dual)
    if not settings.kernel_elastic:
        return run_st.replace(kernel="xla")  # see kernel_elastic
    lanes, warps = settings.kernel_elastic_lanes, settings.kernel_elastic_warps
    return run_st.replace(kernel_lanes=settings.kernel_lanes if lanes is None else lanes,
                          kernel_warps=settings.kernel_warps if warps is None else warps)


def _phase2(prog, elim, sol1, dims, settings, active=None):
    """Elastic re-solve of lanes the main phase left unconverged (converged lanes kept).

    dims: internal ConeDims; with blocks and linear cones only, the blocked elastic core
    (with second-order cones the rows of a vehicle form many short runs, and on the
    CPU the dense core measured faster). active: lanes
    to solve (the others start done); with it the loop exits early."""
    lay, degree = _layout_internal(dims), dims.degree
    run_st = elastic_run_settings(settings)
    core = _elastic(prog, elim, settings.elastic_penalty, None if lay[2] else dims)
    it = _cold_start(core, lay)
    if active is not None:
        it = it.replace(done=~active | (sol1.status == Status.CONVERGED))
    it, (rx, rz, gap) = _run(core, it, lay, degree, run_st, settings.elastic_iterations, refine=True,
                             early_exit=active is not None)
    x = elim.x_p + _mv(_elastic_basis(elim, settings.elastic_penalty), it.a)
    res = jnp.sqrt(jnp.sum((_mv(prog.A, x) - prog.b) ** 2, axis=0))
    # INFEASIBLE needs the cones met (primal residual within 1e3 tol, relative);
    # optimality of the least-squares point may lag on degenerate lanes (dual_res
    # says by how much). cone_violation in SolverInfo reports the exact violation.
    primal_ok = _amax(rz) <= 1e3 * settings.tol * (1.0 + _amax(core.h))
    status = jnp.where(primal_ok & (res > settings.infeasible_tol), Status.INFEASIBLE, Status.MAX_ITER)
    sol2 = _Solution(
        x=x,
        s=it.s,
        z=it.z,
        elastic=jnp.ones_like(gap),
        status=status.astype(jnp.int32),
        steps=sol1.steps + it.steps,
        primal_res=_amax(rz),
        dual_res=_amax(rx),
        gap=gap,
    )
    keep = sol1.status == Status.CONVERGED
    return jax.tree.map(lambda a, b: jnp.where(keep, a, b), sol1, sol2)


def _forward(prog, elim, x0, dims, settings, chunk=None, buffer=None):
    """Both phases on lane-last data (L a multiple of chunk, if given); the elastic
    phase only on lanes that need it: gathered into buffers of ``buffer`` lanes
    (default ``compact_fraction`` of L) when there are many lanes, else behind a
    lax.cond."""
    return _forward_elim(prog, elim, x0, dims, settings, chunk, buffer)[0]


def _forward_elim(prog, elim, x0, dims, settings, chunk=None, buffer=None, orig_dims=None):
    """_forward, also returning the (lane-last) elimination. orig_dims given: prog, elim
    (or None) and x0 are BATCH-MAJOR and unprepared (slack order of orig_dims); each
    chunk is moved to lane-last and prepared inside the chunk loop, and the elastic
    phase gathers its lanes from the batch-major program (see solve_batch)."""
    lay, deg = _layout_internal(dims), dims.degree
    bm = orig_dims is not None
    L = prog.q.shape[0 if bm else -1]
    cap = _capacity(L, settings) if buffer is None or settings.compact_fraction <= 0 else min(buffer, L)
    if chunk and not cap and not bm:  # compaction off: each chunk on its own, as without buffers
        sol = _map_chunks(lambda t: _forward(t[0], t[1], t[2], dims, settings), (prog, elim, x0), chunk)
        return sol, elim
    prep = None
    if bm:

        def prep(p, e, x):
            p, e, x = jax.tree.map(lambda a: jnp.moveaxis(a, 0, -1), (p, e, x))
            p, e = _prepare(p, orig_dims, e)
            return p, e, x

    sol, elim = _phase1(prog, elim, x0, lay, deg, settings, chunk, cap, prep)
    if not settings.elastic:
        return sol, elim
    ecap = min(L, max(cap, _ELASTIC_MIN_BUFFER))
    if bm:

        def elastic_bm(c, s1, active):
            e, p = c
            p = _prepare(jax.tree.map(lambda a: jnp.moveaxis(a, 0, -1), p), orig_dims, e)[0]
            return _phase2(p, e, s1, dims, settings, active)

        return _on_lanes(elastic_bm, elim, sol, sol.status != Status.CONVERGED, ecap, const_lanes_first=prog), elim
    if cap:

        def elastic(pe, s1, active):
            return _phase2(pe[0], pe[1], s1, dims, settings, active)

        return _on_lanes(elastic, (prog, elim), sol, sol.status != Status.CONVERGED, ecap), elim
    sol = lax.cond(
        jnp.all(sol.status == Status.CONVERGED),
        lambda s: s,
        lambda s: _phase2(prog, elim, s, dims, settings),
        sol,
    )
    return sol, elim


@functools.lru_cache(maxsize=None)
def _one_lane_forward(dims: ConeDims, settings: SolverSettings, warm: bool):
    """_forward of one problem (lane axis of size 1) whose ``jax.vmap`` solves the whole
    batch as lanes (batch axis moved to the lane axis): the lane-last layout, and the
    straggler and elastic buffers, survive vmap (a plain vmap would turn the elastic
    lax.cond into a select that always runs it, and put the batch on the major axis)."""

    @jax.custom_batching.custom_vmap
    def fwd(prog, elim, x0):
        return _forward(prog, elim, x0 if warm else None, dims, settings)

    @fwd.def_vmap
    def _rule(axis_size, in_batched, prog, elim, x0):
        def to_lanes(a, batched):
            a = a[..., 0]
            return jnp.moveaxis(a, 0, -1) if batched else jnp.broadcast_to(a[..., None], a.shape + (axis_size,))

        args = jax.tree.map(to_lanes, (prog, elim, x0), tuple(in_batched))
        sol = _forward(args[0], args[1], args[2] if warm else None, dims, settings)
        out = jax.tree.map(lambda a: jnp.moveaxis(a, -1, 0)[..., None], sol)
        return out, jax.tree.map(lambda _: True, out)

    return fwd


# ---------------------------------------------------------------------------
# Implicit differentiation.


@pytree_dataclass
class _Primal:
    """The float part of a solution that the relaxed point starts from (lane-last)."""

    x: jax.Array
    s: jax.Array
    z: jax.Array
    elastic: jax.Array


def _relaxed_points(prog, elim, sol, lay, degree, settings):
    """Newton steps from the solution to s o z = kappa e, for the main and the elastic problem."""
    a1 = _coords(elim.N, sol.x - elim.x_p)
    a2 = jnp.concatenate([a1, float(np.sqrt(settings.elastic_penalty)) * (_mv(prog.A, sol.x) - prog.b)], axis=0)
    # Elastic multipliers are ~ rho |A x - b|, so its relaxation is scaled by sqrt(rho)
    # (s = kappa / z must stay well above the rounding of s_0 - |s_1|).
    kappa_el = settings.kappa * float(np.sqrt(settings.elastic_penalty))
    out = []
    for core, a, kap in (
        (_reduced(prog, elim), a1, settings.kappa),
        (_elastic(prog, elim, settings.elastic_penalty), a2, kappa_el),
    ):
        it, _ = _run(core, _start(a, sol.s, sol.z), lay, degree, settings, settings.relax_iterations, kap, True)
        out.append(it)
    return out


@functools.partial(jax.custom_vjp, nondiff_argnums=(0, 1))
def _implicit_x(settings, dims, prog, elim, sol):
    del settings, dims, prog, elim
    return sol.x


def _implicit_fwd(settings, dims, prog, elim, sol):
    it1, it2 = _relaxed_points(prog, elim, sol, _layout_internal(dims), dims.degree, settings)
    return sol.x, (prog, elim, sol, it1.a, it1.s, it1.z, it2.a, it2.s, it2.z)


def _outer(u, v):
    return u[:, None] * v[None]


def _implicit_bwd(settings, dims, res, xbar):
    """Adjoint of the relaxed KKT system (see module docstring); everything lane-last."""
    prog, elim, sol, a1, s1, z1, a2, s2, z2 = res
    lay = _layout_internal(dims)
    rho = settings.elastic_penalty
    grads = []
    for core, (a, s, z), T, elastic in (
        (_reduced(prog, elim), (a1, s1, z1), elim.N, False),
        (_elastic(prog, elim, rho), (a2, s2, z2), _elastic_basis(elim, rho), True),
    ):
        scal, _, Gs, fac = _newton(core, s, z, lay)
        x = elim.x_p + _mv(T, a)
        w = _chol_solve(fac, _mtv(T, xbar))
        u1 = _mv(T, w)
        u3 = _apply(scal, _cmv(Gs, w), lay, True)  # W^-2 G u1
        if elastic:
            y = rho * (_mv(prog.A, x) - prog.b)
            u2 = float(np.sqrt(rho)) * w[elim.N.shape[1] :]
        else:
            y = -_mtv(elim.R, _mv(prog.P, x) + prog.q + _mtv(prog.G, z))
            u2 = _mtv(elim.R, xbar - _mv(prog.P, u1) - _mtv(prog.G, u3))
        grads.append(
            ConeProgram(
                P=-_outer(u1, x),
                q=-u1,
                A=-(_outer(y, u1) + _outer(u2, x)),
                b=u2,
                G=-(_outer(z, u1) + _outer(u3, x)),
                h=u3,
            )
        )
    use2 = sol.elastic > 0.5
    pbar = jax.tree.map(lambda g1, g2: jnp.where(use2, g2, g1), grads[0], grads[1])
    # Safety net: a lane whose relaxed point could not be formed gets a zero gradient
    # (never NaN); tests check that this does not happen on the test problems.
    finite = functools.reduce(jnp.logical_and, [jnp.all(jnp.isfinite(g), axis=tuple(range(g.ndim - 1))) for g in jax.tree.leaves(pbar)])
    pbar = jax.tree.map(lambda g: jnp.where(finite, g, 0.0), pbar)
    zeros = lambda t: jax.tree.map(jnp.zeros_like, t)  # noqa: E731
    return pbar, zeros(elim), zeros(sol)


_implicit_x.defvjp(_implicit_fwd, _implicit_bwd)


# ---------------------------------------------------------------------------
# Public entry points.


def _prepare(prog, dims, elim):
    """Lane-last program: symmetric P, slack rows grouped; elimination computed if absent."""
    perm = _layout(dims)[0]
    G, h = (prog.G, prog.h) if perm is None else (prog.G[perm], prog.h[perm])
    prog_i = ConeProgram(P=0.5 * (prog.P + _t(prog.P)), q=prog.q, A=prog.A, b=prog.b, G=G, h=h)
    if elim is None:
        elim = _eliminate(lax.stop_gradient(prog_i.A), lax.stop_gradient(prog_i.b))
    return prog_i, lax.stop_gradient(elim)


def _finish(prog, prog_i, dims, elim, sol, settings, batch_major=False):
    """Attach the implicit gradient to x and build SolverInfo (original slack order), lane-last.

    batch_major: ``prog`` has the lanes on its leading axis (``prog_i`` is lane-last
    either way; it is only read when differentiating)."""
    x = _implicit_x(settings, _internal_dims(dims), prog_i, elim, _Primal(x=sol.x, s=sol.s, z=sol.z, elastic=sol.elastic))
    perm = _layout(dims)[0]
    z = sol.z if perm is None else jnp.zeros_like(sol.z).at[perm].set(sol.z)
    xs = lax.stop_gradient(x)
    pg = lax.stop_gradient(prog)
    if batch_major:  # row products over the minor axis; only the (M,) slack is moved
        xb = jnp.moveaxis(xs, -1, 0)
        slack = jnp.moveaxis(pg.h - jnp.sum(pg.G * xb[:, None, :], axis=-1), 0, -1)
        wres = jnp.sum(pg.A * xb[:, None, :], axis=-1) - pg.b
        wrench = jnp.sqrt(jnp.sum(wres**2, axis=-1))
    else:
        slack = pg.h - _mv(pg.G, xs)
        wrench = jnp.sqrt(jnp.sum((_mv(pg.A, xs) - pg.b) ** 2, axis=0))
    if perm is not None:
        slack = slack[perm]
    info = SolverInfo(
        status=sol.status,
        iterations=sol.steps,
        primal_res=sol.primal_res,
        dual_res=sol.dual_res,
        gap=sol.gap,
        wrench_residual=wrench,
        cone_violation=jnp.maximum(-jnp.min(_min_eig(slack, _layout_internal(dims)), axis=0), 0.0),
        z=z,
    )
    return x, info


def solve(
    prog: ConeProgram,
    dims: ConeDims,
    x0: jax.Array | None = None,
    elim: Elimination | None = None,
    *,
    settings: SolverSettings = F64,
):
    """Solve one cone program; returns (x (n,), SolverInfo).

    Args:
      prog: problem data (traced; differentiable in every field, reverse mode).
      dims: cone sizes (static).
      x0: warm start (e.g. the previous control step's solution); None: cold start.
      elim: x_p, N, R of A x = b (e.g. closed form); None: Householder QR of A.
      settings: static settings (``F64`` default; ``F32`` for float32).

    Under ``jax.vmap`` the forward solve has its own batching rule
    (``jax.custom_batching.custom_vmap``): the batch becomes the lane axis, as in
    :func:`solve_batch` without chunks, so stragglers and the elastic phase run
    on gathered buffers only. Write the flight for one sample and vmap it, once:
    under a second vmap the rule's branches (the backtracking's ``lax.cond``)
    become selects that run both sides, so flatten several batch axes into one.
    """
    out = _solve_lanes(_lanes(prog), dims, None if x0 is None else x0[..., None], None if elim is None else _lanes(elim), settings)
    return _unlanes(out)


def _solve_lanes(prog, dims, x0, elim, settings, chunk=None, buffer=None):
    prog_i, elim = _prepare(prog, dims, elim)
    ps = lax.stop_gradient(prog_i)
    x0s = None if x0 is None else lax.stop_gradient(x0)
    idims = _internal_dims(dims)
    L = prog.q.shape[-1]
    if L == 1:  # solve(): one problem; under vmap the batch becomes lanes (custom_vmap)
        warm = x0s is not None
        sol = _one_lane_forward(idims, settings, warm)(ps, elim, x0s if warm else jnp.zeros_like(prog.q))
    elif chunk is None or chunk >= L:
        sol = _forward(ps, elim, x0s, idims, settings, buffer=buffer)
    else:  # pad to whole chunks with copies of the last lane
        pad = -(-L // chunk) * chunk - L
        widen = lambda a: jnp.concatenate([a, jnp.repeat(a[..., -1:], pad, axis=-1)], axis=-1) if pad else a  # noqa: E731
        ps, elim_c, x0c = jax.tree.map(widen, (ps, elim, x0s))
        sol = jax.tree.map(lambda a: a[..., :L], _forward(ps, elim_c, x0c, idims, settings, chunk, buffer if buffer else 4 * chunk))
    return _finish(prog, prog_i, dims, elim, lax.stop_gradient(sol), settings)


def solve_batch(
    prog: ConeProgram,
    dims: ConeDims,
    x0: jax.Array | None = None,
    elim: Elimination | None = None,
    *,
    settings: SolverSettings = F64,
    chunk: int | None = None,
    buffer: int | None = None,
):
    """:func:`solve` over a leading batch axis of every array in prog (and x0, elim).

    Same results as ``jax.vmap(solve)``; internally the batch is the minor axis.
    chunk: the first ``compact_after`` iterations run ``chunk`` lanes at a time
    (``lax.map``: better cache use on a CPU; 8 lanes is best on an AVX-512 CPU in
    float64, see docs/performance.md). Each chunk is moved to the lane axis inside
    that loop, so the batch-major program is never transposed whole. None: one
    chunk (best on a GPU).
    buffer: lanes per straggler / elastic buffer; default 4 * chunk, or
    ``compact_fraction`` of the batch without chunks.
    """
    last = lambda t: None if t is None else jax.tree.map(lambda a: jnp.moveaxis(a, 0, -1), t)  # noqa: E731
    B = prog.q.shape[0]
    if chunk is None or chunk >= B or settings.compact_fraction <= 0:
        x, info = _solve_lanes(last(prog), dims, last(x0), last(elim), settings, chunk, buffer)
        return jax.tree.map(lambda a: jnp.moveaxis(a, -1, 0), (x, info))
    # Batch-major path: pad to whole chunks with copies of the last problem.
    pad = -(-B // chunk) * chunk - B
    widen = lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)], axis=0) if pad else a  # noqa: E731
    ps, el, x0s = jax.tree.map(widen, lax.stop_gradient((prog, elim, x0)))
    sol, elim_l = _forward_elim(ps, el, x0s, _internal_dims(dims), settings, chunk, buffer if buffer else 4 * chunk,
                                orig_dims=dims)
    sol, elim_l = jax.tree.map(lambda a: a[..., :B], (sol, elim_l))
    # The lane-last prepared program feeds only the implicit gradient (dead code otherwise).
    prog_i, elim_l = _prepare(last(prog), dims, elim_l)
    x, info = _finish(prog, prog_i, dims, elim_l, lax.stop_gradient(sol), settings, batch_major=True)
    return jax.tree.map(lambda a: jnp.moveaxis(a, -1, 0), (x, info))
