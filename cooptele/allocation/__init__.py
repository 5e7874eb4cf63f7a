"""Force allocation (9)-(16): one interface, solvers chosen by config."""

from cooptele.allocation import closed_form, ipm
from cooptele.allocation.problem import AllocationInfo, AllocationProblem, Status

SOLVERS = {"closed_form": closed_form.allocate, "ipm": ipm.allocate}


def allocate(params, prob):
    """Dispatch on the static ``params.solver``: (f (n, 3) object frame, AllocationInfo)."""
    if params.solver not in SOLVERS:
        raise ValueError(f"allocation.solver: unknown solver {params.solver!r}; known: {sorted(SOLVERS)}")
    return SOLVERS[params.solver](params, prob)


__all__ = ["AllocationInfo", "AllocationProblem", "Status", "allocate", "SOLVERS"]
