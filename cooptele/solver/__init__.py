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
  fraction-to-the-boundary step (on second-order cones 0.9 + 0.09 min(1, t_max),
  ``ipm.STEP_FRACTION_BLOCKED``). At most ``iterations`` steps; a lane freezes
  (``jnp.where``) once converged, and the loop ends when every lane has.
- **Small dense linear algebra unrolled**: Cholesky and triangular solves are
  Python loops over static indices (no LAPACK call in the batched loop).
- **The verdict, and out of reach (elastic phase).** A lane that has not converged
  after ``iterations`` keeps its last iterate when that meets every cone to
  ``infeasible_tol`` (it meets A x = b exactly): MAX_ITER, feasible but not optimal.
  Otherwise it is re-solved with A x = b met in least squares and the cones that
  ``ConeDims.soft`` names relaxed by v: minimise 0.5 x^T P x + q^T x + rho/2 |A x - b|^2
  + rho_s/2 |v|^2 (``elastic_penalty``, ``soft_penalty``; rho >> rho_s: A x = b first),
  every other cone kept, in coordinates x = x_p + N a + R y / sqrt(rho), R = A^+, so
  the penalties are |y|^2 / 2 and |v'|^2 / 2. Status INFEASIBLE when that solution
  misses A x = b or a cone by more than ``infeasible_tol``; MAX_ITER otherwise. An
  unconverged re-solve ends at its iterate nearest convergence, not its last: its
  penalty leaves a dual-residual floor beyond which the iterates degrade.
- **Straggler buffers.** With many lanes, every lane runs ``compact_after``
  iterations; the unconverged ones are then gathered (argsort, fixed-size
  buffers, a while_loop over as many buffers as they fill) to finish the main
  phase, and again for the elastic phase, each buffer stopping once all its
  lanes are done. Converged lanes cost nothing more; the per-lane arithmetic is
  unchanged. A lane whose step is rejected there without convergence stops at
  once: it would recompute the same rejected step to the end.
- **One fused kernel for QPs on a GPU** (``SolverSettings(kernel=Kernel(...))``): with
  linear cones only, the main-phase iterations (and with ``Kernel.elastic`` the
  elastic ones) run as one Pallas kernel per tile of lanes
  (:mod:`cooptele.solver.pallas_qp`), each lane until it is done; same
  method and tests.
- **Gradients by implicit differentiation** (``jax.custom_vjp``), never by
  unrolling: the backward pass linearises the KKT conditions with the
  complementarity relaxed to s o z = kappa e (``kappa`` a setting), at a point
  reached by ``relax_iterations`` Newton steps from the solution. Reverse mode
  only (grad, vjp, jacrev).

Modules: ``types`` (ConeProgram, SolverSettings, SolverInfo, Status), ``cones``
(ConeDims, internal slack order, Jordan algebra, NT scaling, step to the boundary),
``elimination`` (x = x_p + N a), ``lanes`` and ``unrolled`` (lane-last small dense
linear algebra), ``ipm`` (the interior-point iterations), ``phases`` (main and
elastic phase, straggler buffers), ``implicit`` (the gradient), ``pallas_qp`` (the
fused QP kernel) and ``api`` (:func:`solve`, :func:`solve_batch`). The package knows
nothing of vehicles: :mod:`cooptele.allocation` builds the allocation's program.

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

from cooptele.solver.api import solve, solve_batch
from cooptele.solver.cones import ConeDims, cone_violation, nt_scaling
from cooptele.solver.elimination import Elimination, eliminate, elimination_from_nullspace
from cooptele.solver.lanes import spd_solve
from cooptele.solver.phases import compaction_start, elastic_run_settings
from cooptele.solver.types import F32, F64, ConeProgram, Kernel, SolverInfo, SolverSettings, Status

__all__ = ["F32", "F64", "ConeDims", "ConeProgram", "Elimination", "Kernel", "SolverInfo", "SolverSettings", "Status",
           "compaction_start", "cone_violation", "elastic_run_settings", "eliminate", "elimination_from_nullspace",
           "nt_scaling", "solve", "solve_batch", "spd_solve"]
