"""MJX against MuJoCo C, step by step, on the same model and applied forces."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from cooptele.model import geometry, mjcf
from cooptele.sim import plant
from cooptele.model.state import observe

from helpers import paper_setup

QPOS_TOL = 1e-5
STEPS = 500


def _controls(nu, steps, hover):
    t = np.arange(steps)[:, None] * 1e-3
    k = np.arange(nu)[None, :]
    return hover * (1 + 0.25 * np.sin(2 * np.pi * (1.0 + 0.37 * k) * t + k))


@pytest.mark.parametrize("with_offsets", [False, True])
def test_qpos_agree_over_500_steps(with_offsets):
    s = paper_setup()
    cfg = s.cfg
    off = np.array([[0.03, 0.0], [-0.021, 0.021], [0.0, -0.03]]) if with_offsets else np.zeros((3, 2))
    sample = s.sample(off)
    grasp = plant.true_grasp(s.params, sample)
    # C: a model compiled directly at the true contacts (nominal mounting of the vehicles)
    nominal = geometry.grasp_from_config(cfg, np.zeros((3, 2)))
    mc = mjcf.build_model(cfg, jax.device_get(grasp), nominal)
    dc = mujoco.MjData(mc)
    # MJX: the nominal model with the true contacts put into its traced body_pos/body_quat
    mx = plant.plant_model(s.model, s.params, grasp)
    dx = mjx.make_data(mx)
    hover = (cfg.object.mass / 3 + cfg.vehicles.mass) * 9.81 / 4
    ctrl = _controls(mc.nu, STEPS, hover)

    step = jax.jit(lambda d, u: mjx.step(mx, d.replace(ctrl=u)))
    worst = 0.0
    for k in range(STEPS):
        dc.ctrl[:] = ctrl[k]
        mujoco.mj_step(mc, dc)
        dx = step(dx, jnp.asarray(ctrl[k]))
        err = np.max(np.abs(np.asarray(dx.qpos) - dc.qpos))
        worst = max(worst, err)
        assert err < QPOS_TOL, f"qpos differs by {err:.2e} at step {k} (offsets={with_offsets})"
    assert np.linalg.norm(dc.qpos[:3]) > 1e-3  # the forces really moved the team
    # the sensor model reads what MuJoCo C computes for every vehicle body
    mujoco.mj_forward(mc, dc)
    st = observe(jnp.asarray(dc.qpos), jnp.asarray(dc.qvel), grasp.neutral)
    for i in range(3):
        b = mujoco.mj_name2id(mc, mujoco.mjtObj.mjOBJ_BODY, f"vehicle{i}")
        np.testing.assert_allclose(np.asarray(st.R_v[i]), dc.xmat[b].reshape(3, 3), atol=1e-9)
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(mc, dc, mujoco.mjtObj.mjOBJ_BODY, b, vel, 1)  # local frame
        np.testing.assert_allclose(np.asarray(st.w_v[i]), vel[:3], atol=1e-9)
        r_i = dc.xmat[1].reshape(3, 3).T @ (dc.xpos[b] - dc.xpos[1])  # eq. (4), object frame
        np.testing.assert_allclose(np.asarray(grasp.r[i]), r_i, atol=1e-9)
