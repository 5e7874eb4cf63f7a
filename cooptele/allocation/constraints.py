"""The constraints (9)-(13) of the allocation, each declared once in :data:`TABLE`.

A constraint is a name, a unit, its equation, its margin chi (13) (chi <= 0 is
satisfied; evaluated on any force, e.g. what was applied) and its rows of the conic
program (16) (a linear row, or a second-order cone of dimension 3 or 4, on one
vehicle's thrust). The program (:mod:`cooptele.allocation.program`), the metrics and
the reports all read this table.

Modelling choices (docs/modeling.md, "Constraints"):
- (9)-(10) act on the thrust f_i. The cone (9) is written with the half-angle gamma
  itself: a_i^T f_i >= cos(gamma) |f_i|, a_i the joint's cone axis (the paper's
  beta = sqrt(1+theta^2)/theta would make the half-angle pi/2 - gamma).
- (11)-(12) act on the force that reaches the contact, d_i = f_i - m_i (a_i + g w_3)
  (eq. 5 with the sign of a force applied *by* the vehicle *to* the tool): the thrust
  less the vehicle's weight and inertial force; the massless rigid tool carries it, and
  the torque tau_i = r_b,i x d_i, to the disc.
- n_i points out of the object, so n_i^T d_i > 0 pulls the disc off and the disc is
  pressed with N_i = k^m - n_i^T d_i. Slip, twist and peel are all bounded by that
  pressing force (the paper writes |k^m + f^T n| and, for peel, r_d k^m; both are wrong
  in sign or miss the normal force).
- The lower thrust bound |f_i| >= f_min is non-convex; the program keeps its convex
  inner restriction u_i^T f_i >= f_min, u_i the direction of the previous thrust.
- Out of reach, the joint cone (9) gives way first (``soft``): the wrench is met and the
  cone is exceeded by the least amount; (10)-(12) are kept (docs/modeling.md).
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp

from cooptele import so3
from cooptele.model.geometry import Grasp
from cooptele.model.params import ContactLimits, VehicleParams
from cooptele.struct import pytree_dataclass


@pytree_dataclass
class Limits:
    """Scalar limits of (9)-(12) as the program reads them (N, m, -)."""

    f_max: jax.Array
    f_min: jax.Array
    cos_gamma: jax.Array
    k: jax.Array
    mu_s: jax.Array
    mu_t: jax.Array  # m
    r_d: jax.Array  # m
    f_frag: jax.Array


def limits(vehicle: VehicleParams, contact: ContactLimits) -> Limits:
    return Limits(f_max=vehicle.f_max, f_min=vehicle.f_min, cos_gamma=vehicle.cos_gamma, k=contact.k_m,
                  mu_s=contact.mu_s, mu_t=contact.mu_t, r_d=contact.r_d, f_frag=contact.fragility)


@pytree_dataclass
class Forces:
    """What the margins read, for n vehicles (object frame): thrust f (n, 3), its norm and
    its component along the cone axis, the contact force in contact coordinates d_c
    (o, t, n) and torque tau_c, the pull n^T d and the pressing force N = k - n^T d."""

    f: jax.Array
    f_norm: jax.Array
    axial: jax.Array
    d_c: jax.Array
    tau_c: jax.Array
    pull: jax.Array
    press: jax.Array


@pytree_dataclass
class Vehicle:
    """What the rows of one vehicle read (object frame, (3,) each): the contact normal n,
    tangent t and o = t x n, the vehicle's predicted load w, the tool lever r_b, the cone
    axis a, the linearisation direction u of the lower thrust bound."""

    n: jax.Array
    t: jax.Array
    o: jax.Array
    w: jax.Array
    r_b: jax.Array
    a: jax.Array
    u: jax.Array


@dataclasses.dataclass(frozen=True)
class Constraint:
    """One constraint of (13).

    Attributes:
      name, unit, equation: as reported (``unit`` of the margin).
      cone: "linear", "soc4" or "soc3": the cone its program rows lie in.
      rows: linear rows per vehicle (a cone is one).
      margin: (Forces, Limits) -> (n,) chi, <= 0 satisfied.
      program: (Vehicle, Limits) -> (G (rows, 3), h (rows,)) with G f_i + s = h, s in the
        cone (linear: s >= 0; soc: s_0 >= |s_1:|), f_i the vehicle's thrust.
      soft: given up, by the least amount, when the wrench is out of reach of the whole
        program (the degradation policy, docs/modeling.md "Allocation (15)-(16)"); the
        others are kept even then.
    """

    name: str
    unit: str
    equation: str
    cone: str
    rows: int
    margin: Callable
    program: Callable
    soft: bool = False


def _stack(*rows):
    return jnp.stack(rows)


def _twist_rows(v: Vehicle, lim: Limits):
    c = jnp.cross(v.n, v.r_b)  # n^T (r_b x d) = c^T d
    plus, minus = c + lim.mu_t * v.n, -c + lim.mu_t * v.n
    return _stack(plus, minus), _stack(lim.mu_t * lim.k + plus @ v.w, lim.mu_t * lim.k + minus @ v.w)


def _peel_rows(v: Vehicle, lim: Limits):
    ct, co = jnp.cross(v.t, v.r_b), jnp.cross(v.o, v.r_b)
    return (_stack(lim.r_d * v.n, -ct, -co),
            _stack(lim.r_d * (lim.k + v.n @ v.w), -ct @ v.w, -co @ v.w))


def _z3(v):
    return jnp.zeros(3, v.n.dtype)


TABLE: tuple[Constraint, ...] = (
    Constraint("cone", "N", "(9)", "soc4", 1,
               lambda F, L: L.cos_gamma * F.f_norm - F.axial,
               lambda v, L: (-jnp.concatenate([v.a[None] / L.cos_gamma, jnp.eye(3, dtype=v.n.dtype)]),
                             jnp.zeros(4, v.n.dtype)), soft=True),
    Constraint("thrust_max", "N", "(10)", "soc4", 1,
               lambda F, L: F.f_norm - L.f_max,
               lambda v, L: (-jnp.concatenate([_z3(v)[None], jnp.eye(3, dtype=v.n.dtype)]),
                             jnp.concatenate([L.f_max[None], _z3(v)]))),
    Constraint("thrust_min", "N", "(10)", "linear", 1,
               lambda F, L: L.f_min - F.f_norm,
               lambda v, L: (-v.u[None], -L.f_min[None])),
    Constraint("fragility", "N", "(11)", "linear", 1,
               lambda F, L: -F.pull - L.f_frag,
               lambda v, L: (-v.n[None], (L.f_frag - v.n @ v.w)[None])),
    Constraint("slip", "N", "(12) slip", "soc3", 1,
               lambda F, L: so3.safe_norm(F.d_c[:, :2], 1e-9) - L.mu_s * F.press,
               lambda v, L: (_stack(L.mu_s * v.n, -v.t, -v.o),
                             _stack(L.mu_s * (L.k + v.n @ v.w), -v.t @ v.w, -v.o @ v.w))),
    Constraint("pull_off", "N", "(12) pull-off", "linear", 1,
               lambda F, L: F.pull - L.k,
               lambda v, L: (v.n[None], (L.k + v.n @ v.w)[None])),
    Constraint("twist", "N m", "(12) twist", "linear", 2,
               lambda F, L: jnp.abs(F.tau_c[:, 2]) - L.mu_t * F.press,
               _twist_rows),
    Constraint("peel", "N m", "(12) peel", "soc3", 1,
               lambda F, L: so3.safe_norm(F.tau_c[:, :2], 1e-9) - L.r_d * F.press,
               _peel_rows),
)

NAMES = tuple(c.name for c in TABLE)
UNITS = tuple(c.unit for c in TABLE)
EQUATIONS = tuple(c.equation for c in TABLE)
COUNT = len(TABLE)


def contact_wrench(d, grasp: Grasp):
    """Force and torque at each disc in its contact frame.

    d (n, 3) object frame -> (d_c (n, 3) = (o, t, n) components, tau_c (n, 3))."""
    tau = jnp.cross(grasp.r_b, d)
    d_c = jnp.einsum("nij,ni->nj", grasp.frame, d)
    tau_c = jnp.einsum("nij,ni->nj", grasp.frame, tau)
    return d_c, tau_c


def margins(f, d, grasp: Grasp, vehicle: VehicleParams, contact: ContactLimits, eps=1e-9):
    """chi of (13) for every vehicle: (n, COUNT), order NAMES; <= 0 is satisfied.

    f: (n, 3) thrust, d: (n, 3) force at the contact, both in the object frame.
    """
    d_c, tau_c = contact_wrench(d, grasp)
    lim = limits(vehicle, contact)
    forces = Forces(f=f, f_norm=so3.safe_norm(f, eps), axial=jnp.einsum("ni,ni->n", f, grasp.cone_axis),
                    d_c=d_c, tau_c=tau_c, pull=d_c[:, 2], press=lim.k - d_c[:, 2])
    return jnp.stack([c.margin(forces, lim) for c in TABLE], axis=-1)
