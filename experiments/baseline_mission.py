"""The teleoperated mission of :mod:`cooptele.sim.mission` the way a user would write it
without cooptele: MuJoCo C ``mj_step`` once per 1 kHz haptic tick, everything else in
NumPy, one sample at a time.

Ported from cooptele (read the JAX and mirror it): the haptic device (7)
(``cooptele.master.device``), the feedback (21)-(26) (``cooptele.master.feedback``), the
surrogate operator (``cooptele.master.operator``: camera line of sight, OU perception
error, reaction delay line, visual tracker / dead reckoning, route pursuit, arm), the
team's sphere cover and its clearance to the ground and boxes
(``cooptele.scenario.collision``), and the mission bookkeeping and metrics of
``cooptele.sim.mission`` (``OperatorSource.tick``, ``end_period``, ``finalize``). The flight controllers,
margins and flight metrics come from :mod:`experiments.baseline_numpy`.

Noise: the operator draws three (3,) standard normals per tick (perception, motor,
hidden drift) and two at start. :func:`numpy_noise` draws them with NumPy (what a user
would do: same law, its own stream); :func:`jax_noise` reproduces the JAX operator's
exact stream from its PRNG key (for the agreement test).

A sample stops at completion, collision or divergence (a user's loop would ``break``;
the JAX batch flies on frozen, which changes no metric).
"""

from __future__ import annotations

import dataclasses
import os
import time
from types import SimpleNamespace

import mujoco
import numpy as np

from experiments import baseline_numpy as bl

TOOL_ROD_RADIUS = 0.008  # cooptele.sim.mission
TOOL_SPHERES = 4
HOLD_RADIUS = 0.1  # cooptele.master.operator._HOLD_RADIUS
FELT_TAU = 0.1  # cooptele.master.operator._FELT_TAU

TIMED_OUT, COMPLETED, COLLIDED, DIVERGED = 0, 1, 2, 3  # cooptele.sim.metrics.Outcome


# --------------------------------------------------------------------------- inputs


def _ns(tree):
    """A cooptele pytree dataclass -> SimpleNamespace of float64 arrays (recursively)."""
    import jax

    out = {}
    for f in dataclasses.fields(tree):
        v = getattr(tree, f.name)
        if dataclasses.is_dataclass(v):
            out[f.name] = _ns(v)
        elif isinstance(v, (int, float, str)) and f.metadata.get("static", False):
            out[f.name] = v
        else:
            a = np.asarray(jax.device_get(v))
            out[f.name] = a.astype(np.float64) if a.dtype.kind == "f" else a
    return SimpleNamespace(**out)


@dataclasses.dataclass(frozen=True)
class MissionPlan:
    """The flight Plan plus MissionParams as NumPy (``m``: device, feedback, env, covers)."""

    flight: bl.Plan
    m: SimpleNamespace


def plan_from_mission(setup, mission_params) -> MissionPlan:
    return MissionPlan(flight=bl.plan_from_setup(setup), m=_ns(mission_params))


def subject_dict(subject) -> SimpleNamespace:
    """One subject's OperatorParams (un-batched) as NumPy."""
    return _ns(subject)


def numpy_noise(rng: np.random.Generator, ticks: int):
    """(init (2, 3), per-tick (ticks, 3, 3): perception, motor, drift) standard normals."""
    return rng.standard_normal((2, 3)), rng.standard_normal((ticks, 3, 3))


def jax_noise(key, ticks: int):
    """The JAX operator's exact normals (operator_init / operator_step) from ``key``."""
    import jax
    import jax.numpy as jnp

    dtype = jnp.float64 if jax.config.jax_enable_x64 else jnp.float32
    key, k_p, k_m = jax.random.split(key, 3)
    init = jnp.stack([jax.random.normal(k_p, (3,), dtype), jax.random.normal(k_m, (3,), dtype)])

    def step(k, _):
        k, kp, km, kd = jax.random.split(k, 4)
        return k, jnp.stack([jax.random.normal(x, (3,), dtype) for x in (kp, km, kd)])

    _, per_tick = jax.lax.scan(step, key, None, length=ticks)
    return np.asarray(init, np.float64), np.asarray(per_tick, np.float64)


# --------------------------------------------------------------------------- small math


def safe_norm0(x):
    """device/collision safe_norm: sqrt(sum x^2), 0 at 0."""
    return np.sqrt(np.sum(x * x, -1))


def clip_norm(f, limit):
    return f * (limit / max(safe_norm0(f), limit))


def soft_clip(v, r):
    """cooptele.master.operator.soft_clip: the norm through r tanh(|v|/r)."""
    n = safe_norm0(v)
    return v * (r * np.tanh(n / r) / max(n, 1e-12))


def _logsumexp(x):
    m = np.max(x)
    return m + np.log(np.sum(np.exp(x - m)))


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


# --------------------------------------------------------------------------- device (7)


def _wall_profile(p, delta):
    pc = min(max(p, 0.0), delta)
    g = pc * pc / (2.0 * delta) if p < delta else p - 0.5 * delta
    return g, pc / delta


def wall_force(dv, x, v):
    k, b, delta = dv.wall_stiffness, dv.wall_damping, dv.wall_smoothing
    r = safe_norm0(x[:2])
    n_r = np.array([x[0] / max(r, 1e-12), x[1] / max(r, 1e-12), 0.0])
    g_r, a_r = _wall_profile(r - dv.workspace_radius, delta)
    f_r = -(k * g_r + b * a_r * (v @ n_r)) * n_r
    n_z = np.array([0.0, 0.0, np.sign(x[2])])
    g_z, a_z = _wall_profile(abs(x[2]) - dv.workspace_half_height, delta)
    f_z = -(k * g_z + b * a_z * (v @ n_z)) * n_z
    return f_r + f_z


def device_step(dv, x_m, v_m, x_d, f_h, f_c, dt):
    f_act = clip_norm(f_c, dv.force_limit)
    passive = -dv.damping * v_m - dv.coulomb * np.tanh(v_m / dv.coulomb_vel) + wall_force(dv, x_m, v_m)
    v_new = v_m + dt * (f_h + f_act + passive) / (dv.mass + dv.hand_mass)
    x_new = x_m + dt * v_new
    return x_new, v_new, x_d + dt * dv.velocity_scale * x_new


# --------------------------------------------------------------------------- feedback (21)-(26)


def feedback(fb, x_m, v_m, d, n_o, v_o, x_d, v_d, x, v, force_limit):
    """(f_c, f_o unweighted): (21) with (22)-(26) as in cooptele.master.feedback."""
    n = safe_norm0(x_m)
    sat = x_m if n <= fb.x_max else x_m * (fb.x_max / max(n, fb.x_max))
    f_m = -fb.k_h * sat - fb.b_h * v_m
    d_res = d - v_o * abs(v_o) / (2.0 * fb.a_max)
    if d_res <= 0.0:
        level = 1.0
    else:
        level = min(fb.k_o * max(1.0 + v_o, 0.0) / d_res, 1.0)
    f_o = fb.f_o_max * level * n_o
    f_e = fb.tracking_sign * (fb.k_1 * (x_d - x) + fb.k_2 * (v_d - v))
    f_sum = fb.w_centring * f_m + fb.w_obstacle * f_o + fb.w_tracking * f_e
    return clip_norm(f_sum, force_limit), f_o


# --------------------------------------------------------------------------- world


def clearance(centres, radii, vels, env):
    """(d, n_o, v, index, obstacle, d_soft) of collision.clearance; ground then boxes."""
    P = centres.shape[0]
    B = env.box_center.shape[0]
    sdf = np.empty((P, 1 + B))
    nrm = np.zeros((P, 1 + B, 3))
    sdf[:, 0] = centres[:, 2] - env.ground_z
    nrm[:, 0, 2] = 1.0
    rows = np.arange(P)
    for b in range(B):
        rel = centres - env.box_center[b]
        s = np.where(rel >= 0.0, 1.0, -1.0)
        q = np.abs(rel) - env.box_half[b]
        q_pos = np.maximum(q, 0.0)
        out_norm = safe_norm0(q_pos)
        q_max = np.max(q, -1)
        sdf[:, 1 + b] = out_norm + np.minimum(q_max, 0.0)
        outside = q_max > 0.0
        n_out = s * q_pos / np.where(outside, out_norm, 1.0)[:, None]
        n_in = np.zeros((P, 3))
        n_in[rows, np.argmax(q, -1)] = 1.0
        nrm[:, 1 + b] = np.where(outside[:, None], n_out, s * n_in)
    d_pairs = sdf - radii[:, None]
    flat = int(np.argmin(d_pairs))
    i, o = divmod(flat, 1 + B)
    tau = env.temperature
    return (d_pairs[i, o], nrm[i, o], -(vels[i] @ nrm[i, o]), i, o,
            -tau * _logsumexp(-d_pairs.reshape(-1) / tau))  # fmt: skip


def _segment_hits_box(a, b, lo, hi):
    delta = b - a
    par = np.abs(delta) < 1e-12
    safe = np.where(par, 1.0, delta)
    t1, t2 = (lo - a) / safe, (hi - a) / safe
    inside = (a >= lo) & (a <= hi)
    t_lo = np.where(par, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    t_hi = np.where(par, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    return max(np.max(t_lo), 0.0) <= min(np.min(t_hi), 1.0)


def visible(env, points):
    """camera_view: any point seen from env.camera past every box."""
    lo, hi = env.box_center - env.box_half, env.box_center + env.box_half
    for p in points:
        if not any(_segment_hits_box(env.camera, p, lo[b], hi[b]) for b in range(lo.shape[0])):
            return True
    return False


def rigid_cover(m, grasp: bl.Grasp):
    """Object cover plus TOOL_SPHERES spheres per tool rod (contact -> joint), object frame."""
    s = (np.arange(TOOL_SPHERES) + 0.5) / TOOL_SPHERES
    seg = grasp.r - grasp.contact  # (n, 3)
    tc = grasp.contact[:, None] + s[None, :, None] * seg[:, None]
    half = safe_norm0(seg) / (2.0 * TOOL_SPHERES)
    tr = np.repeat(np.sqrt(TOOL_ROD_RADIUS**2 + half**2), TOOL_SPHERES)
    return np.concatenate([m.object_centres, tc.reshape(-1, 3)]), np.concatenate([m.object_radii, tr])


def team_spheres(m, grasp, rigid_c, rigid_r, s: bl.State):
    """mission.team_spheres: (centres (P,3), radii (P,), velocities (P,3), joints (n,3))."""
    n = grasp.r.shape[0]
    w_world = s.R @ s.w
    arm_r = rigid_c @ s.R.T
    c_r, v_r = s.p + arm_r, s.v + bl.cross(w_world, arm_r)
    arm_j = grasp.r @ s.R.T
    joints, v_joints = s.p + arm_j, s.v + bl.cross(w_world, arm_j)
    arm = s.R_v @ m.hubs.T  # (n, 3, 5)
    arm = np.swapaxes(arm, -1, -2)  # (n, 5, 3)
    w_v_world = (s.R_v @ s.w_v[:, :, None])[:, :, 0]
    c_v = joints[:, None] + arm
    v_v = v_joints[:, None] + bl.cross(np.broadcast_to(w_v_world[:, None], arm.shape), arm)
    c = np.concatenate([c_r, c_v[:, 0], c_v[:, 1:].reshape(-1, 3)])
    v = np.concatenate([v_r, v_v[:, 0], v_v[:, 1:].reshape(-1, 3)])
    r = np.concatenate([rigid_r, np.full(n, m.hub_radii[0]), np.tile(m.hub_radii[1:], n)])
    return c, r, v, joints


# --------------------------------------------------------------------------- operator


class Operator:
    """operator_init / operator_step of one subject, with pre-drawn normals."""

    def __init__(self, subj, noise_init, noise_ticks):
        self.p = subj
        start = subj.waypoints[0]
        self.buf = np.tile(np.concatenate([start, [1.0]])[None], (subj.buffer_len, 1))
        self.head = 0
        self.percept_err = noise_init[0].copy()
        self.motor = subj.motor_noise * noise_init[1]
        self.p_hat = start.copy()
        self.v_hat = np.zeros(3)
        self.segment = 0
        self.speed_int = np.zeros(3)
        self.hand = np.zeros(3)
        self.felt = np.zeros(3)
        self.noise = noise_ticks
        wp = subj.waypoints
        self._a, self._b = wp[:-1], wp[1:]
        self._ab = self._b - self._a
        self._len = safe_norm0(self._ab)
        self._cum = np.concatenate([[0.0], np.cumsum(self._len)])

    def _spring_model(self, x):
        n = safe_norm0(x)
        r = self.p.spring_reach
        return -self.p.spring_k * (x if n <= r else x * (r / max(n, r)))

    def _carrot(self, p):
        a, ab = self._a, self._ab
        n_seg = a.shape[0]
        t = np.clip(np.sum((p - a) * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
        dist = safe_norm0(p - (a + t[:, None] * ab))
        seg = self.segment
        nxt = min(seg + 1, n_seg - 1)
        if seg < n_seg - 1 and (t[seg] >= 1.0 or dist[nxt] < dist[seg]):
            seg = nxt
        self.segment = seg
        cum, lengths = self._cum, self._len
        s = min(cum[seg] + t[seg] * lengths[seg] + self.p.lookahead, cum[-1])
        j = int(np.clip(np.sum(cum[1:-1] <= s), 0, n_seg - 1))
        frac = (s - cum[j]) / max(lengths[j], 1e-12)
        return a[j] + frac * ab[j]

    def step(self, tick, position, camera, vis, x_m, v_m, dt):
        """One tick: f_h (3,) N."""
        P = self.p
        xi_p, xi_m, xi_d = self.noise[tick]
        a = np.exp(-dt / P.percept_tau)
        err = a * self.percept_err + np.sqrt(1.0 - a * a) * xi_p
        ray = position - camera
        dist = safe_norm0(ray)
        u = ray / max(dist, 1e-9)
        shaped = err + (P.depth_factor - 1.0) * (err @ u) * u
        y = position + P.percept_noise * dist * shaped
        # reaction delay
        n = self.buf.shape[0]
        self.buf[self.head, :3] = y
        self.buf[self.head, 3] = 1.0 if vis else 0.0
        lag = int(np.clip(np.round(P.delay / dt), 0, n - 1))
        late = self.buf[(self.head - lag) % n].copy()
        self.head = (self.head + 1) % n
        seen = late[3] > 0.5
        # tracker / dead reckoning
        if seen:
            e = late[:3] - self.p_hat
            p_hat = self.p_hat + dt * (self.v_hat + e / P.tau_pos)
            v_hat = self.v_hat + dt * e / (P.tau_pos * P.tau_vel)
        else:
            p_hat = self.p_hat + dt * self.v_hat + P.hidden_drift * np.sqrt(dt) * xi_d
            blend = 1.0 - np.exp(-dt / P.memory_tau)
            v_hat = self.v_hat + blend * (P.gain_belief * x_m - self.v_hat)
        # intent
        carrot = self._carrot(p_hat)
        to_c = carrot - p_hat
        heading = to_c / max(safe_norm0(to_c), 1e-9)
        d_target = safe_norm0(P.waypoints[-1] - p_hat)
        speed = min(P.cruise_speed * d_target / P.slow_radius, P.cruise_speed)
        speed = max(speed, P.min_speed * min(d_target / HOLD_RADIUS, 1.0))
        speed = speed / (1.0 + safe_norm0(self.felt) / P.force_slow)
        v_want = speed * heading
        c = 1.0 / P.gain_belief
        speed_int = self.speed_int * np.exp(-dt / P.speed_leak)
        if seen:
            speed_int = speed_int + dt * P.speed_gain * c * (v_want - v_hat)
        speed_int = clip_norm(speed_int, P.reach)
        target = soft_clip(c * v_want + speed_int, P.reach)
        target = target - self._spring_model(target) / P.k_arm
        # arm
        hand = self.hand + (dt / P.tau_muscle) * (target - self.hand)
        am = np.exp(-dt / P.motor_tau)
        motor = am * self.motor + P.motor_noise * np.sqrt(1.0 - am * am) * xi_m
        f_arm = P.k_arm * (hand - x_m) - P.b_arm * v_m
        f_h = f_arm + motor
        unexpected = -f_arm - self._spring_model(x_m)
        self.felt = self.felt + (dt / FELT_TAU) * (unexpected - self.felt)
        self.percept_err, self.motor, self.p_hat, self.v_hat = err, motor, p_hat, v_hat
        self.speed_int, self.hand = speed_int, hand
        return f_h


# --------------------------------------------------------------------------- the mission


class MissionFlyer:
    """One worker's engine for the mission (nominal C model compiled once)."""

    def __init__(self, plan: MissionPlan):
        self.plan = plan
        self.model = mujoco.MjModel.from_xml_string(plan.flight.xml)
        self.data = mujoco.MjData(self.model)

    def fly(self, offsets, subj, noise, record: bool = False):
        """Fly one mission: (metrics dict, log dict or None).

        ``subj``: :func:`subject_dict` of one subject; ``noise``: (init, per-tick) normals
        (:func:`numpy_noise` or :func:`jax_noise`) with at least ``periods * control_every`` ticks.
        """
        fp, M = self.plan.flight, self.plan.m
        P = fp.p
        dev, fbk, env = M.device, M.feedback, M.env
        g = bl.true_grasp(fp, offsets)
        m, d = self.model, self.data
        bl.set_contacts(m, fp, g)
        mujoco.mj_resetData(m, d)
        ce, dt = fp.control_every, fp.dt
        rigid_c, rigid_r = rigid_cover(M, g)
        op = Operator(subj, *noise)
        s = bl.State(d.qpos, d.qvel, g.neutral)
        f_prev = bl.hover_allocation(P, s)
        x_m, v_m, x_d = np.zeros(3), np.zeros(3), d.qpos[0:3].copy()
        flight = bl.Acc()
        dist0 = np.sqrt(np.sum((d.qpos[0:3] - env.target) ** 2) + 1e-24)
        a = dict(ticks=0, completed=False, collided=False, diverged=False, t_f=np.nan, t_collision=np.nan,
                 collision_point=np.full(3, np.nan), collision_com=np.full(3, np.nan), collision_part=-1,
                 collision_obstacle=-1, t_diverged=np.nan, min_clearance=np.inf, lse_clearance=-1e6,
                 clearance_penalty=0.0, effort_sq=0.0, effort_abs=0.0, feedback_abs=0.0, feedback_max=0.0,
                 obstacle_max=0.0, dist_int=0.0, min_dist=dist0, dist=dist0)  # fmt: skip
        T = env.temperature
        logs = {"qpos": [], "x_d": [], "x_m": []} if record else None
        active = True
        div = P["divergence_error"]
        for k in range(M.periods):
            if not active:
                break
            qpos0, qvel0 = d.qpos.copy(), d.qvel.copy()
            v_d_ref = dev.velocity_scale * x_m
            thrust, f_w, _, n_sat, _ = bl.control(P, None, s, x_d, v_d_ref, f_prev)
            d.ctrl[:] = thrust.reshape(-1)
            dev0 = (x_m, v_m, x_d)
            a0 = dict(a)
            op0 = _op_snapshot(op)
            still = active
            for j in range(ce):
                tick = k * ce + j
                st = s if j == 0 else bl.State(d.qpos, d.qvel, g.neutral)
                centres, radii, vels, joints = team_spheres(M, g, rigid_c, rigid_r, st)
                vis = visible(env, np.concatenate([st.p[None], joints]))
                f_h = op.step(tick, st.p, env.camera, vis, x_m, v_m, dt)
                dd, n_o, v_o, idx, obs_i, d_soft = clearance(centres, radii, vels, env)
                v_d = dev.velocity_scale * x_m
                f_c, f_o = feedback(fbk, x_m, v_m, dd, n_o, v_o, x_d, v_d, st.p, st.v, dev.force_limit)
                new_dev = device_step(dev, x_m, v_m, x_d, f_h, f_c, dt)
                t = tick * dt
                dist = np.sqrt(np.sum((st.p - env.target) ** 2) + 1e-24)
                hit = still and dd <= 0.0
                done = still and not hit and dist < env.completion_radius
                was = still
                still = was and not hit and not done
                if was:
                    a["min_clearance"] = min(a["min_clearance"], dd)
                    a["lse_clearance"] = np.logaddexp(a["lse_clearance"], -d_soft / T)
                    a["min_dist"] = min(a["min_dist"], dist)
                    a["dist"] = dist
                if hit:
                    a.update(collided=True, t_collision=t, collision_point=centres[idx].copy(),
                             collision_com=st.p.copy(), collision_part=idx, collision_obstacle=obs_i)  # fmt: skip
                if done:
                    a.update(completed=True, t_f=t)
                if still:
                    fc_n = np.sqrt(f_c @ f_c + 1e-24)
                    a["ticks"] += 1
                    a["clearance_penalty"] += dt * max(M.clearance_margin - d_soft, 0.0) ** 2
                    a["effort_sq"] += dt * (f_h @ f_h)
                    a["effort_abs"] += dt * np.sqrt(f_h @ f_h + 1e-24)
                    a["feedback_abs"] += dt * fc_n
                    a["feedback_max"] = max(a["feedback_max"], fc_n)
                    a["obstacle_max"] = max(a["obstacle_max"], fbk.w_obstacle * np.sqrt(f_o @ f_o + 1e-24))
                    a["dist_int"] += dt * dist
                    x_m, v_m, x_d = new_dev
                    mujoco.mj_step(m, d)  # qacc: at the state before the step
                elif j == 0:
                    mujoco.mj_forward(m, d)  # frozen at once: the margins still need qacc here
                if j == 0:
                    qacc = d.qacc.copy()
            chi, _, _ = bl.applied_margins(P, s, thrust, qacc, g)
            e_p = dev0[2] - s.p  # x_d of the period start is the pose reference
            pos_err = float(np.sqrt(e_p @ e_p + 1e-18))
            att_err = float(bl.rotation_angle(s.R))
            healthy = bool(np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)) and pos_err < div)
            diverge = active and not healthy
            if diverge:  # restore the period's start (state, device, operator, mission)
                d.qpos[:], d.qvel[:] = qpos0, qvel0
                x_m, v_m, x_d = dev0
                a = a0
                _op_restore(op, op0)
                a.update(diverged=True, t_diverged=k * dt * ce)
            ok = active and healthy
            if ok:
                flight.update(True, k, pos_err, att_err, chi, n_sat, float(np.max(thrust)))
                f_prev = f_w
            elif diverge:
                flight.diverged_step = k
            active = still and not diverge
            s = bl.State(d.qpos, d.qvel, g.neutral)
            if record:
                logs["qpos"].append(d.qpos.copy())
                logs["x_d"].append(x_d.copy())
                logs["x_m"].append(x_m.copy())
        met = _finalize(a, flight, fp, M)
        if record:
            logs = {k: np.asarray(v) for k, v in logs.items()}
        return met, logs


def _op_snapshot(op: Operator):
    return (op.buf.copy(), op.head, op.percept_err, op.motor, op.p_hat, op.v_hat, op.segment, op.speed_int, op.hand)


def _op_restore(op: Operator, snap):
    (op.buf, op.head, op.percept_err, op.motor, op.p_hat, op.v_hat, op.segment, op.speed_int, op.hand) = snap


def _finalize(a, flight: bl.Acc, fp: bl.Plan, M) -> dict:
    dt = fp.dt
    flown = a["ticks"] * dt
    flown_safe = max(flown, dt)
    outcome = (COMPLETED if a["completed"] else COLLIDED if a["collided"] else
               DIVERGED if a["diverged"] else TIMED_OUT)  # fmt: skip
    T = M.env.temperature
    return dict(
        outcome=outcome, completed=a["completed"], t_f_s=a["t_f"], collided=a["collided"],
        collision_time_s=a["t_collision"], collision_point_m=a["collision_point"],
        collision_com_m=a["collision_com"], collision_part=a["collision_part"],
        collision_obstacle=a["collision_obstacle"], diverged=a["diverged"], diverged_time_s=a["t_diverged"],
        timed_out=not (a["completed"] or a["collided"] or a["diverged"]), flown_time_s=flown,
        min_clearance_m=a["min_clearance"], final_distance_m=a["dist"], min_distance_m=a["min_dist"],
        effort_sq_N2s=a["effort_sq"], mean_hand_force_N=a["effort_abs"] / flown_safe,
        mean_feedback_force_N=a["feedback_abs"] / flown_safe, max_feedback_force_N=a["feedback_max"],
        max_obstacle_force_N=a["obstacle_max"], flight=flight.finalize(dt * fp.control_every),
        soft_min_clearance_m=-T * a["lse_clearance"], loss_clearance=a["clearance_penalty"],
        smooth_completion=_sigmoid((M.env.completion_radius - a["dist"]) / M.completion_softness),
        loss_distance=a["dist_int"] / (M.periods * fp.control_every * dt),
    )  # fmt: skip


# --------------------------------------------------------------------------- pools

_WORKER: MissionFlyer | None = None


def _init_worker(plan: MissionPlan):
    global _WORKER
    _WORKER = MissionFlyer(plan)


def _fly_chunk(jobs):
    out = []
    for offsets, subj, seed in jobs:
        ticks = _WORKER.plan.m.periods * _WORKER.plan.flight.control_every
        out.append(_WORKER.fly(offsets, subj, numpy_noise(np.random.default_rng(seed), ticks))[0])
    return out


def _ping(_):
    return os.getpid()


def run_pool(plan: MissionPlan, offsets, subjects, seeds, workers: int | None = None):
    """Missions over a spawn process pool (NumPy noise from ``seeds``): (metrics, wall s)."""
    import concurrent.futures as cf
    import multiprocessing as mp

    workers = workers or os.cpu_count()
    jobs = list(zip(np.asarray(offsets, float), subjects, seeds))
    chunks = [c for c in (jobs[i::workers] for i in range(workers)) if c]
    with cf.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                                initializer=_init_worker, initargs=(plan,)) as ex:  # fmt: skip
        list(ex.map(_ping, range(workers)))
        t0 = time.perf_counter()
        res = list(ex.map(_fly_chunk, chunks))
        wall = time.perf_counter() - t0
    order = [i for w in range(workers) for i in range(w, len(jobs), workers)]
    out = [None] * len(jobs)
    for i, met in zip(order, [m for c in res for m in c]):
        out[i] = met
    return out, wall
