"""Force allocation (9)-(16): the physics of distributing the pose controller's wrench f_E
over the vehicles. One interface, allocators in the registry :data:`SOLVERS`.

An allocator maps ``(params, AllocationProblem) -> (f (n, 3) object frame, AllocationInfo)``;
``closed_form`` minimises (15) under the wrench equality (14) alone, ``ipm`` solves the
whole program (16) with every constraint of :mod:`cooptele.allocation.constraints`
(conic interior point, :mod:`cooptele.solver`). A new allocator is a function and one
:func:`register` line; tests/test_allocators.py runs every entry through the same checks.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

from cooptele.allocation import closed_form, ipm
from cooptele.allocation.problem import AllocationInfo, AllocationProblem, Status


@dataclasses.dataclass(frozen=True)
class Allocator:
    """A registry entry: ``allocate(params, problem)`` and whether it keeps the constraints
    (9)-(13) (``enforces``) or only the wrench equality."""

    name: str
    allocate: Callable
    enforces: bool


SOLVERS: dict[str, Allocator] = {}


def register(name: str, allocate: Callable, enforces: bool) -> Allocator:
    SOLVERS[name] = Allocator(name, allocate, enforces)
    return SOLVERS[name]


register("closed_form", closed_form.allocate, enforces=False)
register("ipm", ipm.allocate, enforces=True)


def allocate(params, prob):
    """Dispatch on the static ``params.solver``: (f (n, 3) object frame, AllocationInfo)."""
    if params.solver not in SOLVERS:
        raise ValueError(f"allocation.solver: unknown solver {params.solver!r}; known: {sorted(SOLVERS)}")
    return SOLVERS[params.solver].allocate(params, prob)


__all__ = ["Allocator", "AllocationInfo", "AllocationProblem", "SOLVERS", "Status", "allocate", "register"]
