"""The plant's effects: rotor lag, delays, the lossy channel, the estimator, and the true
team in MJX against MuJoCo C with every effect on."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import scipy.linalg

from cooptele.model import geometry, mjcf
from cooptele.model.params import alpha_beta_gains
from cooptele.sim import delay, plant, sensing

from helpers import paper_setup


def test_rotor_follows_a_first_order_lag_and_its_slew_limit():
    s = paper_setup(duration=1.0)
    p = s.params
    tau, dt = float(p.plant.tau), p.dt
    step = jax.jit(lambda t, tgt: plant.rotor_response(p, t, tgt))
    # a small step (below the slew limit): the exact first-order response 1 - exp(-t / tau)
    t = jnp.zeros((3, 4))
    out = []
    for _ in range(100):
        t = step(t, jnp.full((3, 4), 0.2))
        out.append(float(t[0, 0]))
    times = dt * np.arange(1, 101)
    np.testing.assert_allclose(out, 0.2 * (1 - np.exp(-times / tau)), rtol=1e-9, atol=1e-12)
    # a large step: a ramp at the slew limit until the lag takes over
    t = jnp.zeros((3, 4))
    for _ in range(10):
        t = step(t, jnp.full((3, 4), 6.0))
    assert float(t[0, 0]) == pytest.approx(10 * dt * float(p.plant.rate_limit), rel=1e-9)


def test_delay_line_returns_the_value_written_delay_steps_ago():
    line = delay.line_init(jnp.array(-1.0), 8)
    outs = []
    for i in range(20):
        line = delay.line_push(line, jnp.array(float(i)), i)
        outs.append(float(delay.line_read(line, i, 3)))
    assert outs[:3] == [-1.0, -1.0, -1.0]  # the initial value before step 0
    assert outs[3:] == [float(i) for i in range(17)]


def _reference_receiver(n, delay_steps, extra, lost):
    """Event-by-event: packet i (payload i) arrives at i + delay + extra[i] unless lost;
    the receiver holds the newest packet (highest send index) that has arrived."""
    held, out = -1, []
    for t in range(n):
        arrived = [i for i in range(t + 1) if not lost[i] and i + delay_steps + extra[i] <= t]
        if arrived and max(arrived) > held:
            held = max(arrived)
        out.append(held)
    return out


def test_channel_holds_the_newest_arrived_packet_under_jitter_and_loss():
    n, d, jit_, loss = 300, 10, 5, 0.2
    step = jax.jit(lambda ch, x, i, key: delay.channel_step(ch, x, i, d, jit_, loss, key))
    ch = delay.channel_init(jnp.array(-1.0), 128)
    key = jax.random.PRNGKey(3)
    out, extra, lost = [], [], []
    for i in range(n):
        k = jax.random.fold_in(key, i)
        ch, y = step(ch, jnp.array(float(i)), i, k)
        out.append(int(y))
        k_j, k_l = jax.random.split(k)  # the draws channel_step makes
        extra.append(int(jax.random.randint(k_j, (), 0, jit_ + 1)))
        lost.append(bool(jax.random.uniform(k_l, (), jnp.float64) < loss))
    assert out == _reference_receiver(n, d, extra, lost)
    assert 0.1 < np.mean(lost) < 0.3 and len(set(extra)) == jit_ + 1  # the draws do what they say
    ages = np.arange(n)[20:] - np.asarray(out[20:])
    assert ages.min() >= d and np.all(np.diff(out) >= 0)  # never early, never back in time
    # a finished sample's link (write False) sends nothing and stays as it was
    held, _ = delay.channel_step(ch, jnp.array(7.0), n, 0, 0, 0.0, key, write=False)
    jax.tree.map(np.testing.assert_array_equal, held, ch)
    # switched off, the channel passes the payload straight through
    ch = delay.channel_init(jnp.array(-1.0), 128)
    _, y = delay.channel_step(ch, jnp.array(5.0), 0, d, jit_, loss, key, on=False)
    assert float(y) == 5.0


@pytest.mark.parametrize("sigma_a,sigma_z", [(3.0, 5e-4), (3.0, 0.02), (0.5, 1e-3)])
def test_alpha_beta_gains_are_the_steady_state_kalman_gains(sigma_a, sigma_z):
    """Against scipy's discrete algebraic Riccati solver for the piecewise-constant
    white-acceleration model (the one Kalata's tracking index describes)."""
    t = 0.01
    alpha, beta = alpha_beta_gains(sigma_a, sigma_z, t)
    f = np.array([[1.0, t], [0.0, 1.0]])
    g = np.array([[t * t / 2], [t]])
    q = sigma_a**2 * g @ g.T
    h = np.array([[1.0, 0.0]])
    p = scipy.linalg.solve_discrete_are(f.T, h.T, q, np.array([[sigma_z**2]]))
    k = p @ h.T / (h @ p @ h.T + sigma_z**2)
    np.testing.assert_allclose([alpha, beta / t], k.ravel(), rtol=1e-6)


def test_estimator_tracks_a_moving_object_with_less_noise_than_it_measures():
    s = paper_setup(duration=1.0)
    p = s.params.plant
    t_c = s.t_control
    n = 400
    # constant velocity and spin, no latency: the filter's steady-state errors
    p = p.replace(latency=jnp.zeros_like(p.latency))
    v, w = jnp.array([0.3, -0.2, 0.1]), jnp.array([0.0, 0.0, 0.5])
    from cooptele import so3
    from cooptele.model.state import TeamState

    def truth(k):
        r = so3.exp(w * k * t_c)
        return TeamState(p=v * k * t_c, R=r, v=v, w=w, R_v=jnp.tile(r, (3, 1, 1)), w_v=jnp.zeros((3, 3)))

    measure = jax.jit(lambda st, k, key: sensing.measure(p, st, truth(k), k, key, t_c))
    st = sensing.init(truth(0), 8)
    err_p, err_v, err_w = [], [], []
    for k in range(n):
        st, seen = measure(st, k, jax.random.fold_in(jax.random.PRNGKey(0), k))
        err_p.append(np.asarray(seen.p - truth(k).p))
        err_v.append(np.asarray(seen.v - v))
        err_w.append(np.asarray(seen.w - w))
    err_p, err_v, err_w = (np.asarray(e)[100:] for e in (err_p, err_v, err_w))
    sigma = float(p.pos_noise)
    assert np.std(err_p) < 0.9 * sigma  # the filter averages the measurement noise down
    assert abs(np.mean(err_v)) < 0.2 * np.std(err_v) + 1e-4  # unbiased velocity
    assert np.std(err_v) < 0.1  # m/s, usable by the K_D term
    assert np.abs(np.mean(err_w, 0)).max() < 0.05 and np.std(err_w) < 0.5


def test_true_team_in_mjx_matches_mujoco_c_with_every_effect_on():
    """The sample's true object (mass, inertia, CoM), joint damping and friction, and the
    rotors' lag, delay and coefficients: MJX stepped by plant.tick against MuJoCo C fed the
    same produced thrusts and joint torques."""
    s = paper_setup(duration=1.0)
    cfg, params = s.cfg, s.params
    off = np.array([[0.03, 0.0], [-0.021, 0.021], [0.0, -0.03]])
    sample = s.sample(off, key=jax.random.PRNGKey(11))
    tr = plant.draw_truth(params, sample)
    assert abs(float(tr.object_mass) - cfg.object.mass) > 1e-3 and float(jnp.abs(tr.object_com).max()) > 1e-4
    m = plant.plant_model(s.model, params, tr)
    ps = plant.init(m, params, tr)
    hover = float(params.nominal.mass) * 9.81 / 12
    steps = 300
    rng = np.random.default_rng(0)
    set_points = hover * (1 + 0.3 * rng.uniform(-1, 1, (steps // 10, 3, 4)))

    @jax.jit
    def tick(ps, u):
        ps = plant.command(ps, u)
        new = plant.tick(m, params, tr, ps)
        produced = plant.produced_thrust(params, tr, new)
        return new, new.data.qfrc_applied, produced, new.data.qpos

    nominal = geometry.grasp_from_config(cfg, np.zeros((3, 2)))
    mc = mjcf.build_model(cfg, jax.device_get(tr.grasp), nominal)
    mc.body_mass[1] = float(tr.object_mass)
    mc.body_inertia[1] = np.asarray(tr.object_inertia)
    mc.body_ipos[1] = np.asarray(tr.object_com)
    mc.dof_damping[6:] = float(params.plant.joint_damping)
    mc.body_sameframe[1] = 0  # compiled with its CoM at the body origin, C would skip body_ipos
    dc = mujoco.MjData(mc)
    for k in range(steps):
        ps, qfrc, produced, qpos = tick(ps, jnp.asarray(set_points[k // 10]))
        # C steps from the same state with the thrusts the rotors produced over this tick
        # (lagged, delayed, times their coefficients) and the same joint friction torques
        dc.ctrl[:] = np.asarray(produced).reshape(-1)
        dc.qfrc_applied[:] = np.asarray(qfrc)
        mujoco.mj_step(mc, dc)
        err = np.max(np.abs(np.asarray(qpos) - dc.qpos))
        assert err < 1e-5, f"qpos differs by {err:.2e} at tick {k}"
    assert np.abs(np.asarray(produced) - set_points[-1]).max() > 1e-3  # the rotors lag their set points
    assert np.linalg.norm(dc.qpos[:3]) > 1e-3  # the team moved
    assert float(jnp.abs(qfrc[6:]).max()) > 0  # joint friction acted
