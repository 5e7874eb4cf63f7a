"""The allocation's constraints chi_i (13), evaluated as signed margins.

chi <= 0 is satisfied. Modelling choices (docs/modeling.md, "Constraints"):
- (9)-(10) act on the thrust f_i. The cone (9) is written with the
  half-angle gamma itself: a_i^T f_i >= cos(gamma) |f_i|, a_i the joint's
  cone axis (the paper's beta = sqrt(1+theta^2)/theta would make the
  half-angle pi/2 - gamma).
- (11)-(12) act on the force that reaches the contact, d_i = f_i - m_i (a_i + g w_3)
  (eq. 5 with the sign of a force applied *by* the vehicle *to* the tool):
  the thrust less the vehicle's weight and inertial force; the massless
  rigid tool carries it, and the torque tau_i = r_b,i x d_i, to the disc.
- n_i points out of the object, so n_i^T d_i > 0 pulls the disc off and
  the disc is pressed with N_i = k^m - n_i^T d_i. Slip, twist and peel are
  all bounded by that pressing force (the paper writes |k^m + f^T n| and,
  for peel, r_d k^m; both are wrong in sign or miss the normal force).
"""

from __future__ import annotations

import jax.numpy as jnp

from cooptele import so3
from cooptele.model.geometry import Grasp
from cooptele.model.params import ContactLimits, VehicleParams

NAMES = ("cone", "thrust_max", "thrust_min", "fragility", "slip", "pull_off", "twist", "peel")
UNITS = ("N", "N", "N", "N", "N", "N", "N m", "N m")
EQUATIONS = ("(9)", "(10)", "(10)", "(11)", "(12) slip", "(12) pull-off", "(12) twist", "(12) peel")


def contact_wrench(d, grasp: Grasp):
    """Force and torque at each disc in its contact frame.

    d (n, 3) object frame -> (d_c (n, 3) = (o, t, n) components, tau_c (n, 3))."""
    tau = jnp.cross(grasp.r_b, d)
    d_c = jnp.einsum("nij,ni->nj", grasp.frame, d)
    tau_c = jnp.einsum("nij,ni->nj", grasp.frame, tau)
    return d_c, tau_c


def margins(f, d, grasp: Grasp, vehicle: VehicleParams, limits: ContactLimits, eps=1e-9):
    """chi of (13) for every vehicle: (n, 8), order NAMES; <= 0 is satisfied.

    f: (n, 3) thrust, d: (n, 3) force at the contact, both in the object frame.
    """
    fn = so3.safe_norm(f, eps)
    axial = jnp.einsum("ni,ni->n", f, grasp.cone_axis)
    d_c, tau_c = contact_wrench(d, grasp)
    pull = d_c[:, 2]
    press = limits.k_m - pull
    chi = [
        vehicle.cos_gamma * fn - axial,
        fn - vehicle.f_max,
        vehicle.f_min - fn,
        -pull - limits.fragility,
        so3.safe_norm(d_c[:, :2], eps) - limits.mu_s * press,
        pull - limits.k_m,
        jnp.abs(tau_c[:, 2]) - limits.mu_t * press,
        so3.safe_norm(tau_c[:, :2], eps) - limits.r_d * press,
    ]
    return jnp.stack(chi, axis=-1)
