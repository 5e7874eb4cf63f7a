"""Surrogate operators: sampling, delay line, jit/vmap, feedback only through the force,
and a closed loop with a point-mass slave that follows x_d perfectly."""

import inspect
import re

import jax
import jax.numpy as jnp
import numpy as np
import pydantic
import pytest

from cooptele.config.master_schema import EnvironmentConfig, FeedbackConfig, MasterConfig, OperatorConfig
from cooptele.master import device as dv
from cooptele.master import feedback as fb
from cooptele.master import operator as op
from cooptele.scenario import collision as co

DT = 1e-3
ENV = EnvironmentConfig().to_params()
POP = OperatorConfig().to_params(ENV)
DEV = MasterConfig().to_params()
FB_ON = FeedbackConfig().to_params()
FB_OFF = FB_ON.replace(w_centring=jnp.asarray(0.0), w_obstacle=jnp.asarray(0.0), w_tracking=jnp.asarray(0.0))
TEAM_RADIUS = 0.4  # m, one sphere for the point-mass team (the start is 0.5 m from the box)


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


# ----------------------------------------------------------------------------- sampling


def test_sample_subject_reproducible_bounded_and_vmappable():
    key = jax.random.PRNGKey(7)
    a, b = op.sample_subject(POP, key), op.sample_subject(POP, key)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(x, y)
    cohort = jax.jit(jax.vmap(op.sample_subject, in_axes=(None, 0)))(
        POP, jax.random.split(key, 256)
    )
    for name in op.SUBJECT_FIELDS:
        d, v = POP.dists[name], np.asarray(getattr(cohort, name))
        assert np.all(v >= float(d.low) - 1e-12) and np.all(v <= float(d.high) + 1e-12), name
        assert np.std(v) > 0.0, name
    assert 0.12 <= float(cohort.delay.min()) and float(cohort.delay.max()) <= 0.35  # s
    assert set(np.unique(cohort.route)) == {0, 1, 2}
    assert cohort.waypoints.shape == (256, 4, 3)
    np.testing.assert_allclose(cohort.waypoints[:, 0], 0.0)  # start
    np.testing.assert_allclose(cohort.waypoints[:, -1], np.broadcast_to(ENV.target, (256, 3)))


def test_mean_subject_and_routes():
    s = op.mean_subject(POP)
    assert op.ROUTES[int(s.route)] == "right"  # likeliest by default
    assert float(s.delay) == pytest.approx(0.2)
    # Route corners keep the margin (0.9 m) from the box faces (x in [-3.6, -0.6], y in [-3, 3],
    # top at z = 2): the right route at y = -3.9.
    np.testing.assert_allclose(s.waypoints[1], [0.3, -3.9, 0.0])
    np.testing.assert_allclose(s.waypoints[2], [-4.5, -3.9, 0.0])
    over = op.mean_subject(POP, route=0)
    np.testing.assert_allclose(over.waypoints[1], [0.3, 0.0, 2.9])


def test_population_config_validation():
    with pytest.raises(pydantic.ValidationError):
        OperatorConfig(delay_ms={"mean": 200, "std": 10, "low": 250, "high": 300})
    with pytest.raises(pydantic.ValidationError):
        OperatorConfig(delay_ms={"mean": 200, "std": 10, "low": 100, "high": 900})  # > buffer
    with pytest.raises(pydantic.ValidationError):
        OperatorConfig(routes={"over": 0, "left": 0, "right": 0})
    with pytest.raises(pydantic.ValidationError):
        OperatorConfig(handedness="left")


# ----------------------------------------------------------------------------- delay


@pytest.mark.parametrize("lag", [0, 1, 5, 31])
def test_delay_line_delays_by_lag_ticks(lag):
    line = op.delay_init(jnp.array([-1.0]), 32)

    def body(line, t):
        line, out = op.delay_step(line, jnp.array([t], dtype=float), jnp.asarray(lag), t)
        return line, out[0]

    line, out = jax.lax.scan(body, line, jnp.arange(100))
    expect = np.where(np.arange(100) >= lag, np.arange(100) - lag, -1.0)
    np.testing.assert_array_equal(out, expect)
    # a finished sample's line (write False) stays as it was and reads as before
    held, late = op.delay_step(line, jnp.array([100.0]), jnp.asarray(lag), 100, write=False)
    jax.tree.map(np.testing.assert_array_equal, held, line)
    assert float(late[0]) == (100.0 if lag == 0 else 100.0 - lag)


def test_delay_line_writes_a_batch_in_place_at_a_shared_tick():
    """Samples of one batch share the tick: in a loop XLA writes the batch's buffers in
    place (a dynamic-update-slice, no copy of the buffers per tick); each sample reads at
    its own lag."""
    lines = jax.vmap(lambda f: op.delay_init(f, 8))(jnp.zeros((3, 2)))
    step = jax.vmap(op.delay_step, in_axes=(0, 0, 0, None, 0))

    def loop(lines, lags):
        def body(c, t):
            c, out = step(c, jnp.full((3, 2), t, jnp.float32), lags, t, jnp.ones(3, bool))
            return c, out
        return jax.lax.scan(body, lines, jnp.arange(16))

    hlo = jax.jit(loop, donate_argnums=0).lower(lines, jnp.array([0, 1, 2])).compile().as_text()
    assert "dynamic-update-slice" in hlo
    assert not re.search(r"= f32\[3,8,2\]\S* copy\(", hlo), "the delay line's buffers are copied"
    for t in range(6):
        lines, out = step(lines, jnp.full((3, 2), float(t)), jnp.array([0, 1, 2]), t, jnp.ones(3, bool))
    np.testing.assert_array_equal(out[:, 0], [5.0, 4.0, 3.0])


def test_operator_perceives_a_step_exactly_delay_ticks_late():
    s = op.mean_subject(POP).replace(
        delay=jnp.asarray(0.137), percept_noise=jnp.asarray(0.0), motor_noise=jnp.asarray(0.0)
    )
    n = 137
    state = op.operator_init(s, jax.random.PRNGKey(0))
    obs = op.Observation(position=jnp.array([0.0, -1.0, 0.0]), visible=jnp.asarray(True), camera=ENV.camera)
    probe = dv.ProbeState(x=jnp.zeros(3), v=jnp.zeros(3))

    def body(st, tick):
        st, _ = op.operator_step(s, st, obs, probe, DT, tick)
        return st, st.p_hat

    _, p_hat = jax.lax.scan(body, state, jnp.arange(200))
    np.testing.assert_array_equal(p_hat[:n], 0.0)  # still the buffered start
    assert float(p_hat[n, 1]) < 0.0  # the step is seen at tick n


# ----------------------------------------------------------------------------- camera


def test_camera_view_occlusion():
    hidden = op.camera_view(ENV, jnp.array([-2.0, 4.0, 0.0]))
    assert not bool(hidden.visible)
    # A vehicle peeking out above the box makes the team visible.
    peek = op.camera_view(ENV, jnp.array([-2.0, 4.0, 0.0]), jnp.array([[-2.0, 4.0, 3.5]]))
    assert bool(peek.visible)
    assert bool(op.camera_view(ENV, ENV.start).visible)


# ----------------------------------------------------------------------------- closed loop


def _fly(subj, fbp, key, seconds=60.0, radius=TEAM_RADIUS):
    """Operator + device + feedback + a point-mass slave with x = x_d exactly."""

    def body(carry, tick):
        ds, os_, = carry
        x, v = ds.x_d, dv.reference_rate(DEV, ds)
        obs = op.camera_view(ENV, x)
        os_, f_h = op.operator_step(subj, os_, obs, dv.probe_of(ds), DT, tick)
        c = co.clearance(x[None], jnp.array([radius]), v[None], ENV)
        terms = fb.feedback_force(
            fbp, ds.x_m, ds.v_m, c.d, c.n_o, c.v, ds.x_d, v, x, v, DEV.force_limit
        )
        ds = dv.device_step(DEV, ds, f_h, terms.f_c, DT)
        out = dict(x=x, f_h=f_h, box=c.d_pairs[0, 1], ground=c.d_pairs[0, 0], motor=os_.motor,
                   percept=os_.percept_err, obs=obs, probe=dv.probe_of(ds), f_c=terms.f_c)  # fmt: skip
        return (ds, os_), out

    init = (dv.device_init(DEV, ENV.start), op.operator_init(subj, key))
    _, out = jax.lax.scan(body, init, jnp.arange(int(seconds / DT)))
    return out


def _completion(out):
    dist = jnp.linalg.norm(out["x"] - ENV.target, axis=-1)
    done = dist < ENV.completion_radius
    i = jnp.argmax(done)
    return jnp.where(done.any(), i * DT, jnp.inf), i


@pytest.mark.slow
def test_point_mass_mission_reaches_target_without_hitting_the_box():
    # The route logic of each way around the box, at a 1.0 m margin and 0.2 % perception
    # error (the population's margins and depth errors reach down to where the team
    # touches the box, which is how subjects fail).
    wide = OperatorConfig(margin={"mean": 1.0, "std": 0.15, "low": 0.7, "high": 1.5},
                          percept_noise={"mean": 0.002, "std": 0.001, "low": 0.0, "high": 0.006}).to_params(ENV)
    subjects = _stack([op.mean_subject(wide, route=r) for r in range(3)])
    keys = jax.random.split(jax.random.PRNGKey(3), 3)

    def mission(subj, key, fbp):
        out = _fly(subj, fbp, key)
        t_f, i = _completion(out)
        before = jnp.arange(out["box"].shape[0]) <= i
        return t_f, jnp.min(jnp.where(before, out["box"], 9.0)), jnp.min(jnp.where(before, out["ground"], 9.0))

    run = jax.jit(jax.vmap(mission, in_axes=(0, 0, None)))
    times = {}
    for name, fbp in (("on", FB_ON), ("off", FB_OFF)):
        t_f, box, ground = (np.asarray(a) for a in run(subjects, keys, fbp))
        assert np.all(t_f < 60.0), (name, t_f)
        assert np.all(box > 0.0) and np.all(ground > 0.0), (name, box, ground)
        times[name] = t_f
    # The default subject (likeliest route, feedback on) takes about the paper's time.
    assert 25.0 <= times["on"][2] <= 35.0, times


def test_jit_vmap_over_subjects_and_feedback_only_through_the_force():
    keys = jax.random.split(jax.random.PRNGKey(11), 2)
    subjects = jax.vmap(op.sample_subject, in_axes=(None, 0))(POP, keys)
    fly = jax.jit(jax.vmap(lambda s, k, f: _fly(s, f, k, seconds=4.0), in_axes=(0, 0, None)))
    on, off = fly(subjects, keys, FB_ON), fly(subjects, keys, FB_OFF)
    assert on["f_h"].shape == (2, 4000, 3) and np.all(np.isfinite(on["f_h"]))
    assert float(jnp.abs(on["f_c"]).max()) > 0.1 and float(jnp.abs(off["f_c"]).max()) == 0.0
    # Same subject, same key: the noise streams are identical with feedback on and off...
    np.testing.assert_array_equal(on["motor"], off["motor"])
    np.testing.assert_array_equal(on["percept"], off["percept"])
    # ...the hand force differs (through the probe the device force moved)...
    assert float(jnp.abs(on["f_h"] - off["f_h"]).max()) > 1e-3
    # ...and replaying the recorded camera views and probe states alone reproduces f_h:
    # the operator is a function of (subject, key, observations, felt probe) only.
    subj0 = jax.tree.map(lambda a: a[0], subjects)

    def replay(rec):
        def body(st, inp):
            obs, probe_prev, tick = inp
            return op.operator_step(subj0, st, obs, probe_prev, DT, tick)

        probes = jax.tree.map(lambda a: a[0], rec["probe"])
        prev = jax.tree.map(
            lambda p, a0: jnp.concatenate([a0[None], p[:-1]]), probes,
            dv.probe_of(dv.device_init(DEV)),
        )  # fmt: skip
        obs = jax.tree.map(lambda a: a[0], rec["obs"])
        ticks = jnp.arange(prev.x.shape[0])
        _, f_h = jax.lax.scan(body, op.operator_init(subj0, keys[0]), (obs, prev, ticks))
        return f_h

    np.testing.assert_allclose(jax.jit(replay)(on), on["f_h"][0], rtol=0, atol=1e-12)
    # No operator input or parameter can carry the feedback switches.
    assert list(inspect.signature(op.operator_step).parameters) == [
        "params", "state", "observation", "probe", "dt", "tick", "write",
    ]  # fmt: skip
    names = {f for f in op.OperatorParams.__dataclass_fields__}
    assert names.isdisjoint(fb.FeedbackParams.__dataclass_fields__)
    assert not any(w in n for n in names for w in ("feedback", "haptic", "weight"))


# ----------------------------------------------------------------------------- haptic behaviours


def _hold(subj, f_extra, seconds=3.0):
    """The subject on the device with the centring spring (22) alone plus a constant force
    ``f_extra`` (3,) on the probe, the team seen standing at the start (a static view):
    the probe settles where the subject's aimed-for displacement and the forces balance."""
    obs = op.camera_view(ENV, ENV.start)

    def body(carry, tick):
        ds, os_ = carry
        os_, f_h = op.operator_step(subj, os_, obs, dv.probe_of(ds), DT, tick)
        f_c = fb.centring_force(FB_ON, ds.x_m, ds.v_m) + f_extra
        return (dv.device_step(DEV, ds, f_h, f_c, DT), os_), None

    init = (dv.device_init(DEV, ENV.start), op.operator_init(subj, jax.random.PRNGKey(0)))
    (ds, os_), _ = jax.lax.scan(body, init, jnp.arange(int(seconds / DT)))
    return ds.x_m, os_.felt


def test_spring_feed_forward_and_haptic_slowing_on_the_device():
    """A noiseless subject aiming at a constant velocity (no speed integral): with an
    internal spring model equal to the device's (22)-(23) the probe settles at the
    displacement it aims for, without one it falls short by the spring force over the
    arm stiffness; an unexpected 3 N force is felt as 3 N and slows the aim by
    1/(1 + 3 N / force_slow)."""
    base = op.mean_subject(POP, route=2).replace(
        motor_noise=jnp.asarray(0.0), percept_noise=jnp.asarray(0.0), speed_gain=jnp.asarray(0.0),
        spring_k=FB_ON.k_h[0], spring_reach=FB_ON.x_max, force_slow=jnp.asarray(1e9))
    cases = [base, base.replace(spring_k=jnp.asarray(0.0)), base, base.replace(force_slow=jnp.asarray(2.0))]
    push = np.zeros((4, 3))
    heading = (base.waypoints[1] - base.waypoints[0]) / np.linalg.norm(base.waypoints[1] - base.waypoints[0])
    push[2:] = -3.0 * np.asarray(heading)  # against the aimed-for direction
    x_m, felt = jax.jit(jax.vmap(_hold))(_stack(cases), jnp.asarray(push))
    x_m, felt = np.asarray(x_m), np.asarray(felt)
    c, k = 1.0 / float(base.gain_belief), float(base.k_arm)
    k_h, x_max = float(FB_ON.k_h[0]), float(FB_ON.x_max)

    def aim(slow=1.0):
        return float(op.soft_clip(jnp.asarray([c * float(base.cruise_speed) * slow, 0.0, 0.0]), base.reach)[0])

    def settle(a, spring_k, push_n):
        """Where k (a + ff/k - x) = k_h sat(x) + push: the arm (aiming at a, with the
        feed-forward ff of its spring model) against the spring and the push (bisection)."""
        hand = a + spring_k * min(a, x_max) / k
        lo, hi = -1.0, 1.0
        for _ in range(200):
            x = 0.5 * (lo + hi)
            lo, hi = (x, hi) if k * (hand - x) - k_h * min(x, x_max) - push_n > 0 else (lo, x)
        return x

    assert aim() > x_max  # the aimed-for displacement saturates the spring
    np.testing.assert_allclose(np.linalg.norm(x_m[0]), aim(), atol=1e-3)  # feed-forward: on target
    np.testing.assert_allclose(np.linalg.norm(x_m[1]), settle(aim(), 0.0, 0.0), atol=1e-3)  # none: short
    assert aim() - np.linalg.norm(x_m[1]) > 5e-3
    np.testing.assert_allclose(np.linalg.norm(felt[0]), 0.0, atol=0.1)  # the expected spring is not "felt"
    np.testing.assert_allclose(np.linalg.norm(felt[2]), 3.0, atol=0.15)  # the unexpected push is
    np.testing.assert_allclose(np.linalg.norm(x_m[2]), settle(aim(), k_h, 3.0), atol=1.5e-3)  # no slowing
    slow = 1.0 / (1.0 + np.linalg.norm(felt[3]) / 2.0)
    assert slow < 0.5
    np.testing.assert_allclose(np.linalg.norm(x_m[3]), settle(aim(slow), k_h, 3.0), atol=1.5e-3)


def test_soft_clip_is_the_identity_near_zero_and_never_beyond_the_reach():
    r = jnp.asarray(0.075)
    small = jnp.array([1e-4, -2e-4, 0.0])
    np.testing.assert_allclose(op.soft_clip(small, r), small, rtol=1e-5)
    for n in (0.05, 0.075, 0.2, 10.0):
        v = op.soft_clip(jnp.array([n, 0.0, 0.0]), r)
        assert float(jnp.linalg.norm(v)) <= float(r) and float(v[0]) > 0
    g = jax.grad(lambda x: op.soft_clip(jnp.array([x, 0.0, 0.0]), r)[0])(0.2)
    assert np.isfinite(float(g)) and float(g) > 0
