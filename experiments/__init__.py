"""Benchmarks and baselines of cooptele, run from the repository root as modules.

Each writes JSON and runs the baseline a user would otherwise pick in the same run:

- ``python -m experiments.bench_closed_loop``: closed-loop throughput (scripted flight or
  teleoperated mission), JAX/MJX batch against MuJoCo C + NumPy on all cores;
- ``python -m experiments.bench_allocation``: the allocation solvers (ours, qpax,
  jaxopt.OSQP, Clarabel) on identical problems, speed and accuracy;
- ``python -m experiments.bench_ipm_loop``: the constrained allocator's cost in the
  closed loop against the closed form;
- ``python -m experiments.compare_allocators``: constraint violations and tracking in
  the loop, closed form against the constrained allocator;
- ``python -m experiments.sweep_pallas_tiles``: tile shapes of the fused QP kernel (GPU).

``baseline_numpy`` and ``baseline_mission`` are the baselines themselves: the same
closed loop written with MuJoCo C ``mj_step`` and NumPy, one sample at a time.
``bash experiments/gpu.sh TARGET`` runs the GPU benchmarks (see its header).
Every script takes ``--help``.
"""
