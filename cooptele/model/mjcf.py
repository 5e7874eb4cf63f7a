"""The slave as one MuJoCo kinematic tree (eqs. 1-6), generated from a config.

object (free joint, CoM at the body origin)
 └─ tool_i   welded at contact point i, z along the outward normal n_i, massless
     └─ vehicle_i   ball joint at its CoM, ``tool_length`` out along the tool
          4 rotor sites ('+' layout), one actuator each: thrust along body z
          and the rotor's drag moment c_tau * s_k about it.

No contacts and no joint limits: MuJoCo adds no constraint rows, so MJX runs
no constraint solver and reverse-mode gradients stay exact (mjx-facts.md).
The spherical-joint cone (9) is monitored in :mod:`cooptele.sim.metrics`,
not enforced by the engine. Obstacles are handled geometrically elsewhere.
"""

from __future__ import annotations

import jax
import mujoco
import numpy as np

from cooptele import so3
from cooptele.model import shapes
from cooptele.model.geometry import Grasp

# The XML's quaternions: one compiled program for all of them, not an eager op chain each.
_mat_to_quat = jax.jit(so3.mat_to_quat)

# Rotor k sits at angle k*90 deg on the '+' frame; spin signs give the drag moment sign.
ROTOR_ANGLES = np.array([0.0, 0.5, 1.0, 1.5]) * np.pi
ROTOR_SPIN = np.array([-1.0, 1.0, -1.0, 1.0])


def object_inertia(cfg) -> np.ndarray:
    """Principal moments (3,) kg m^2: the config's, or a uniform solid of the shape."""
    o = cfg.object
    if o.inertia is not None:
        return np.asarray(o.inertia, float)
    return np.asarray(shapes.get(o.shape).inertia(o.mass, o.size), float)


def mixer_matrix(arm_length: float, c_tau: float) -> np.ndarray:
    """A with [lambda, u_x, u_y, u_z] = A @ T for rotor thrusts T (4,), '+' layout."""
    x = arm_length * np.cos(ROTOR_ANGLES)
    y = arm_length * np.sin(ROTOR_ANGLES)
    return np.stack([np.ones(4), y, -x, c_tau * ROTOR_SPIN])


def _v(a) -> str:
    return " ".join(f"{float(x):.10g}" for x in np.ravel(a))


def _object_geom(cfg) -> str:
    kind, size = shapes.get(cfg.object.shape).geom(cfg.object.size)
    return f'<geom name="object" type="{kind}" size="{size}" mass="0" rgba="0.55 0.35 0.2 1"/>'


def build_mjcf(cfg, grasp: Grasp, grasp_nominal: Grasp | None = None) -> str:
    """MJCF text of the team with tools at ``grasp``'s contacts.

    ``grasp_nominal`` fixes how each vehicle is mounted on its tool (as built
    for the planned contact); it defaults to ``grasp`` itself.
    """
    grasp_nominal = grasp if grasp_nominal is None else grasp_nominal
    v = cfg.vehicles
    L = cfg.contacts.tool_length
    mass_o = cfg.object.mass
    inertia_o = object_inertia(cfg)
    frames = np.asarray(grasp.frame)
    frames_nom = np.asarray(grasp_nominal.frame)
    contacts = np.asarray(grasp.contact)
    bodies, actuators = [], []
    for i in range(v.count):
        q_tool = np.asarray(_mat_to_quat(frames[i]))
        q_mount = np.asarray(_mat_to_quat(frames_nom[i].T))
        rotors = []
        for k in range(4):
            a = ROTOR_ANGLES[k]
            pos = v.arm_length * np.array([np.cos(a), np.sin(a), 0.0])
            rotors.append(
                f'<site name="v{i}_r{k}" pos="{_v(pos)}" size="0.005"/>'
                f'<geom type="cylinder" pos="{_v(pos + [0, 0, 0.02])}" size="{v.rotor_radius} 0.003" '
                f'mass="0" rgba="0.2 0.2 0.2 0.4"/>'
            )
            actuators.append(
                f'<general name="v{i}_r{k}" site="v{i}_r{k}" gear="0 0 1 0 0 {v.yaw_moment_coefficient * ROTOR_SPIN[k]:.10g}"/>'
            )
        arms = (
            f'<geom type="box" size="{v.arm_length} 0.01 0.008" mass="0" rgba="0.1 0.3 0.8 1"/>'
            f'<geom type="box" size="0.01 {v.arm_length} 0.008" mass="0" rgba="0.1 0.3 0.8 1"/>'
        )
        bodies.append(
            f'<body name="tool{i}" pos="{_v(contacts[i])}" quat="{_v(q_tool)}">'
            f'<geom type="capsule" fromto="0 0 0 0 0 {L}" size="0.008" mass="0" rgba="0.7 0.7 0.7 1"/>'
            f'<geom type="cylinder" size="{cfg.contacts.adhesion.disc_radius} 0.004" mass="0" rgba="0.9 0.6 0.1 1"/>'
            f'<body name="vehicle{i}" pos="0 0 {L}" quat="{_v(q_mount)}">'
            f'<joint name="joint{i}" type="ball"/>'
            f'<inertial pos="0 0 0" mass="{v.mass}" diaginertia="{_v(v.inertia)}"/>'
            f"{arms}{''.join(rotors)}</body></body>"
        )
    p0 = np.asarray(cfg.initial.position)
    q0 = np.asarray(_mat_to_quat(so3.rot_z(np.deg2rad(cfg.initial.yaw_deg))))
    return f"""<mujoco model="cooptele_{cfg.name}">
  <compiler angle="radian"/>
  <default><geom contype="0" conaffinity="0"/></default>
  <option timestep="{cfg.rates.physics_dt}" integrator="Euler" gravity="0 0 -9.81">
    <flag contact="disable" eulerdamp="disable"/>
  </option>
  <worldbody>
    <light pos="0 0 5" dir="0 0 -1"/>
    <body name="object" pos="{_v(p0)}" quat="{_v(q0)}">
      <freejoint name="object"/>
      <inertial pos="0 0 0" mass="{mass_o}" diaginertia="{_v(inertia_o)}"/>
      {_object_geom(cfg)}
      {''.join(bodies)}
    </body>
  </worldbody>
  <actuator>{''.join(actuators)}</actuator>
</mujoco>
"""


def build_model(cfg, grasp: Grasp, grasp_nominal: Grasp | None = None) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(build_mjcf(cfg, grasp, grasp_nominal))


def tool_body_ids(model: mujoco.MjModel, n: int) -> np.ndarray:
    return np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"tool{i}") for i in range(n)])
