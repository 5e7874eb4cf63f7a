"""The team's sphere cover for clearance and collisions: the object, the tool rods, each
vehicle's body and rotor discs, posed on a TeamState."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from cooptele.model import shapes
from cooptele.model.geometry import Grasp
from cooptele.model.mjcf import ROTOR_ANGLES
from cooptele.model.state import TeamState
from cooptele.scenario import collision as co

ROTOR_HUB_Z = 0.02  # m, rotor discs sit 2 cm above the arms (cooptele.model.mjcf)
TOOL_ROD_RADIUS = 0.008  # m, the tool capsule of cooptele.model.mjcf
TOOL_SPHERES = 4  # spheres per tool rod


def object_cover(cfg):
    """(centres (P, 3), radii (P,)) covering the object's surface, object frame."""
    return shapes.get(cfg.object.shape).cover(cfg.object.size)


def vehicle_cover(cfg):
    """(centres (5, 3), radii (5,)), vehicle frame: one body sphere reaching the inner
    edge of the rotor discs (it covers the arms' inner part), one sphere per rotor disc
    of the propeller radius at its hub (the discs' outer rim, the farthest points)."""
    v = cfg.vehicles
    hubs = np.stack([v.arm_length * np.array([np.cos(a), np.sin(a), 0.0]) for a in ROTOR_ANGLES])
    hubs[:, 2] = ROTOR_HUB_Z
    body_r = v.arm_length - v.rotor_radius + 0.01
    centres = np.concatenate([np.zeros((1, 3)), hubs])
    radii = np.array([body_r] + [v.rotor_radius] * 4)
    return centres, radii


def part_names(cfg) -> list[str]:
    """Name of every sphere of the team cover, in the order of :func:`team_spheres`."""
    n = cfg.vehicles.count
    p_o = np.asarray(object_cover(cfg)[1]).shape[0]
    names = [f"object[{j}]" for j in range(p_o)]
    names += [f"tool{i}[{j}]" for i in range(n) for j in range(TOOL_SPHERES)]
    names += [f"vehicle{i}.body" for i in range(n)]
    names += [f"vehicle{i}.rotor{k}" for i in range(n) for k in range(4)]
    return names


def obstacle_names(cfg) -> list[str]:
    return ["ground"] + [f"box{b}" for b in range(len(cfg.environment.boxes))]


def team_spheres(mp, grasp: Grasp, rigid_c, rigid_r, s: TeamState):
    """Posed team cover (``mp``: MissionParams, its hub spheres): centres (P, 3), radii (P,), velocities (P, 3), joints (n, 3).

    ``rigid_c`` (P_r, 3) object-frame centres of the object cover and tool rods (true
    grasp). Vehicles: joint at ``p + R r_i``; their body/rotor spheres rotate with R_v.
    """
    w_world = s.R @ s.w
    c_r, v_r = co.rigid_points(s.p, s.R, s.v, w_world, rigid_c)
    joints, v_joints = co.rigid_points(s.p, s.R, s.v, w_world, grasp.r)
    arm = jnp.einsum("nij,kj->nki", s.R_v, mp.hubs)  # (n, 5, 3)
    w_v_world = jnp.einsum("nij,nj->ni", s.R_v, s.w_v)
    c_v = joints[:, None] + arm
    v_v = v_joints[:, None] + jnp.cross(w_v_world[:, None], arm)
    n = grasp.r.shape[0]
    # Order: rigid (object, tools), vehicle bodies, then rotors vehicle by vehicle.
    c_v = jnp.concatenate([c_v[:, 0], c_v[:, 1:].reshape(-1, 3)])
    v_v = jnp.concatenate([v_v[:, 0], v_v[:, 1:].reshape(-1, 3)])
    r_v = jnp.concatenate([jnp.broadcast_to(mp.hub_radii[0], (n,)), jnp.tile(mp.hub_radii[1:], n)])
    return (jnp.concatenate([c_r, c_v]), jnp.concatenate([rigid_r, r_v]),
            jnp.concatenate([v_r, v_v]), joints)  # fmt: skip


def rigid_cover(mp, grasp: Grasp):
    """Object-frame spheres (centres, radii) of the object (``mp``: MissionParams, its object
    cover) and the n tool rods."""
    tc, tr = jax.vmap(lambda a, b: co.segment_spheres(a, b, TOOL_ROD_RADIUS, TOOL_SPHERES))(
        grasp.contact, grasp.r
    )
    dtype = mp.object_centres.dtype
    c = jnp.concatenate([mp.object_centres, tc.reshape(-1, 3).astype(dtype)])
    r = jnp.concatenate([mp.object_radii, tr.reshape(-1).astype(dtype)])
    return c, r
