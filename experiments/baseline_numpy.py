"""The baseline a user would write without cooptele: MuJoCo C plus NumPy controllers.

The same closed loop as :func:`cooptele.sim.loop.fly`, one sample at a time:

* physics: ``mujoco.mj_step`` on a C ``MjModel`` whose tool bodies are moved to the
  sample's TRUE contacts (``body_pos`` / ``body_quat``, exactly what
  :func:`cooptele.sim.plant.plant_model` does to the MJX model), 1 ms Euler;
* every ``control_every`` steps, with zero-order hold: the pose controller (8), the
  closed-form allocation, the attitude-and-thrust controller (17)-(20) and the rotor
  mixer with clipping, all ported to NumPy from ``cooptele.control`` /
  ``cooptele.allocation``; the margins chi (13) on the applied force with the object
  acceleration of the first sub-step, and the metrics of :mod:`cooptele.sim.metrics`.

Two ways to step the 10 physics steps of a control period (``stepper``):
``"mj_step"`` (``mj_step(m, d)`` once for the qacc of the margins, then
``mj_step(m, d, nstep=9)``) and ``"rollout"`` (``mujoco.rollout.rollout`` of 10 steps
from the carried state; qacc from the first sub-step's velocity change, exact for
Euler with no damping). :func:`run_pool` spreads samples over a process pool (spawn)
or a thread pool.

This module imports only NumPy and MuJoCo (workers stay light); :func:`plan_from_setup`
is the one place that reads a cooptele ``Setup`` (same numbers, converted once).

Mission hook: the teleoperated mission (``cooptele.sim.mission``) is ported in
:mod:`experiments.baseline_mission` on top of the pieces here.
"""

from __future__ import annotations

import dataclasses
import os
import time

import mujoco
import numpy as np

GRAVITY = 9.81
E3 = np.array([0.0, 0.0, 1.0])
VIOLATION_TOL = 1e-3  # cooptele.sim.metrics.VIOLATION_TOL
N_CHI = 8


# --------------------------------------------------------------------------- plain inputs


@dataclasses.dataclass(frozen=True)
class Plan:
    """Everything a worker needs, as plain Python / NumPy (picklable).

    ``p``: dict of float64 arrays (gains, vehicle, limits, nominal team: the numbers of
    ``FlightParams``); ``xml``: MJCF of the nominal team; ``layout``: nominal contact
    azimuths/heights; ``ref_p``/``ref_v``: (K, 3) reference at the control steps.
    """

    xml: str
    tool_ids: tuple
    n: int
    dt: float
    control_every: int
    shape: str
    size: tuple
    tool_length: float
    azimuths: np.ndarray
    heights: np.ndarray
    p: dict
    ref_p: np.ndarray
    ref_v: np.ndarray


def plan_from_setup(setup, duration_steps: int | None = None) -> Plan:
    """Plan of a cooptele ``Setup`` (the only cooptele-aware function here)."""
    import jax

    from cooptele.model import geometry, mjcf
    from cooptele.sim.plant import tool_body_ids

    cfg, fp = setup.cfg, setup.params
    f = lambda x: np.asarray(jax.device_get(x), np.float64)  # noqa: E731
    nominal = geometry.grasp_from_config(cfg, offsets=np.zeros((cfg.vehicles.count, 2)))
    az, h = geometry.layout(cfg)
    g, v, lim, tm = fp.gains, fp.vehicle, fp.limits, fp.nominal
    p = dict(
        kp=f(g.kp), kd=f(g.kd), epsilon=float(f(g.epsilon)), k_r=f(g.k_r), k_omega=f(g.k_omega),
        v_mass=float(f(v.mass)), v_inertia=f(v.inertia), mixer_inv=f(v.mixer_inv),
        rotor_min=float(f(v.rotor_min)), rotor_max=float(f(v.rotor_max)),
        f_min=float(f(v.f_min)), f_max=float(f(v.f_max)), cos_gamma=float(f(v.cos_gamma)),
        k_m=float(f(lim.k_m)), mu_s=float(f(lim.mu_s)), mu_t=float(f(lim.mu_t)),
        r_d=float(f(lim.r_d)), fragility=float(f(lim.fragility)),
        team_mass=float(f(tm.mass)), team_com=f(tm.com), team_inertia=f(tm.inertia),
        G=f(tm.G), G_pinv=f(tm.G_pinv), divergence_error=float(f(fp.divergence_error)),
    )  # fmt: skip
    k = setup.steps if duration_steps is None else duration_steps
    return Plan(
        xml=mjcf.build_mjcf(cfg, jax.device_get(nominal)), tool_ids=tuple(tool_body_ids(fp.n)), n=fp.n,
        dt=fp.dt, control_every=fp.control_every, shape=fp.shape, size=tuple(fp.object_size),
        tool_length=fp.tool_length, azimuths=np.asarray(az, float), heights=np.asarray(h, float), p=p,
        ref_p=np.asarray(setup.ref_p, np.float64)[:k], ref_v=np.asarray(setup.ref_v, np.float64)[:k],
    )  # fmt: skip


# --------------------------------------------------------------------------- small math


def cross(a, b):
    """np.cross for (..., 3), without its overhead on tiny arrays (np.cross: ~16 us)."""
    if a.ndim == 1 and b.ndim == 1:
        a0, a1, a2 = a
        b0, b1, b2 = b
        return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], -1)


def vee(m):
    if m.ndim == 2:
        return np.array([m[2, 1], m[0, 2], m[1, 0]])
    return np.stack([m[..., 2, 1], m[..., 0, 2], m[..., 1, 0]], -1)


def safe_norm(v, eps=1e-12):
    return np.sqrt(np.sum(v * v, -1) + eps * eps)


def quat_to_mat(q):
    """(..., 4) (w, x, y, z), not necessarily unit -> (..., 3, 3)."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def rotation_angle(r):
    c = np.clip((np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    s = np.linalg.norm(vee(r - np.swapaxes(r, -1, -2)), axis=-1) / 2.0
    return np.arctan2(s, c)


def rpy(r):
    return np.stack([np.arctan2(r[..., 2, 1], r[..., 2, 2]), np.arcsin(np.clip(-r[..., 2, 0], -1, 1)),
                     np.arctan2(r[..., 1, 0], r[..., 0, 0])], -1)  # fmt: skip


# --------------------------------------------------------------------------- grasp geometry


@dataclasses.dataclass
class Grasp:
    """As cooptele.model.geometry.Grasp: contact (n,3), frame (n,3,3), r, r_b (n,3), neutral (n,3,3)."""

    contact: np.ndarray
    frame: np.ndarray
    r: np.ndarray
    r_b: np.ndarray
    neutral: np.ndarray


def _surface_point(shape, size, az, h):
    c, s = np.cos(az), np.sin(az)
    if shape == "cylinder":
        rad = size[0]
        return np.array([rad * c, rad * s, h]), np.array([c, s, 0.0])
    if shape == "sphere":
        rad = size[0]
        rho = np.sqrt(max(rad**2 - h**2, 1e-12))
        p = np.array([rho * c, rho * s, h])
        return p, p / rad
    if shape == "box":
        a, b = size[0] / 2, size[1] / 2
        tx, ty = a / max(abs(c), 1e-9), b / max(abs(s), 1e-9)
        if tx <= ty:
            return np.array([tx * c, tx * s, h]), np.array([np.sign(c), 0.0, 0.0])
        return np.array([ty * c, ty * s, h]), np.array([0.0, np.sign(s), 0.0])
    raise ValueError(shape)


def _contact_frame(normal):
    t = np.cross(E3, normal)
    tn = np.linalg.norm(t)
    t = t / max(tn, 1e-12) if tn > 1e-6 else np.array([0.0, 1.0, 0.0])
    return np.stack([np.cross(t, normal), t, normal], -1)


def _shifted_contact(shape, size, az, h, off):
    if shape == "box":
        p, n = _surface_point(shape, size, az, h)
        return p + off[0] * _contact_frame(n)[:, 1] + off[1] * E3, n
    if shape == "cylinder":
        da_norm, dh_norm = size[0], 1.0  # |dp/d az|, |dp/dh|
    else:  # sphere: p = (rho c, rho s, h), rho = sqrt(R^2 - h^2)
        rho = np.sqrt(max(size[0] ** 2 - h**2, 1e-12))
        drho = -h / rho if size[0] ** 2 - h**2 > 1e-12 else 0.0
        da_norm, dh_norm = rho, np.sqrt(drho**2 + 1.0)
    return _surface_point(shape, size, az + off[0] / max(da_norm, 1e-9), h + off[1] / max(dh_norm, 1e-9))


def true_grasp(plan: Plan, offsets) -> Grasp:
    """The grasp at the nominal contacts shifted by ``offsets`` (n, 2) m (geometry.make_grasp)."""
    offsets = np.asarray(offsets, float)
    cs, fs, fn = [], [], []
    for i in range(plan.n):
        a, h = plan.azimuths[i], plan.heights[i]
        _, n_nom = _shifted_contact(plan.shape, plan.size, a, h, np.zeros(2))
        p, n = _shifted_contact(plan.shape, plan.size, a, h, offsets[i])
        cs.append(p)
        fs.append(_contact_frame(n))
        fn.append(_contact_frame(n_nom))
    contact, frame, f_nom = np.array(cs), np.array(fs), np.array(fn)
    r_b = plan.tool_length * frame[:, :, 2]
    neutral = frame @ np.swapaxes(f_nom, -1, -2)
    return Grasp(contact=contact, frame=frame, r=contact + r_b, r_b=r_b, neutral=neutral)


def nominal_grasp_r(plan: Plan) -> np.ndarray:
    return true_grasp(plan, np.zeros((plan.n, 2))).r


def set_contacts(model: mujoco.MjModel, plan: Plan, grasp: Grasp) -> None:
    """Move the tool bodies of ``model`` to ``grasp``'s contacts, in place."""
    for i, b in enumerate(plan.tool_ids):
        model.body_pos[b] = grasp.contact[i]
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(grasp.frame[i]).reshape(-1))
        model.body_quat[b] = q


# --------------------------------------------------------------------------- controllers


class State:
    """TeamState of cooptele.model.state.observe: p, R, v, w; R_v (n,3,3), w_v (n,3)."""

    __slots__ = ("p", "R", "v", "w", "R_v", "w_v")

    def __init__(self, qpos, qvel, neutral):
        qpos, qvel = np.array(qpos), np.array(qvel)  # copies: MjData's arrays change as it steps
        n = neutral.shape[0]
        self.R = quat_to_mat(qpos[3:7])
        self.w = qvel[3:6]
        r_ball = quat_to_mat(qpos[7 : 7 + 4 * n].reshape(n, 4))
        w_ball = qvel[6 : 6 + 3 * n].reshape(n, 3)
        self.R_v = self.R @ neutral @ r_ball
        # R_ball^T neutral^T w_o + w_ball
        w_mount = np.swapaxes(neutral, -1, -2) @ self.w  # (n, 3)
        self.w_v = (np.swapaxes(r_ball, -1, -2) @ w_mount[:, :, None])[:, :, 0] + w_ball
        self.p = qpos[0:3]
        self.v = qvel[0:3]


def team_wrench(P, s: State, a, alpha):
    """pose.team_wrench: (6,) object frame for world accel a and body alpha."""
    m, c, j = P["team_mass"], P["team_com"], P["team_inertia"]
    a_g = s.R.T @ (a + GRAVITY * E3)
    w = s.w
    force = m * (a_g + cross(alpha, c) + cross(w, cross(w, c)))
    torque = j @ alpha + cross(w, j @ w) + m * cross(c, a_g)
    return np.concatenate([force, torque])


def vehicle_load(m_v, s: State, a, alpha, r):
    """control.chain.vehicle_load: m_i (a_i + g w_3) in the object frame, (n, 3)."""
    g_b = s.R.T @ (GRAVITY * E3)
    a_b = s.R.T @ a
    return m_v * (a_b + cross(alpha, r) + cross(s.w, cross(s.w, r)) + g_b)


def hover_allocation(P, s: State):
    zero = np.zeros(3)
    f_e = team_wrench(P, s, zero, zero)
    return (P["G_pinv"] @ f_e).reshape(-1, 3) @ s.R.T


def control(P, r_nom, s: State, p_d, v_d, f_prev_w, with_att=False):
    """control.chain.control with R_d = I, w_d = 0: (thrust (n,4), f_w (n,3), f_E (6,), n_sat, att (n,) or None)."""
    # (8)
    e_p = p_d - s.p
    e_r = 0.5 * vee(s.R - s.R.T)  # attitude_error(R, I)
    kp, kd = P["kp"], P["kd"]
    a = kp[:3] * e_p + kd[:3] * (v_d - s.v)
    alpha = -kp[3:] * e_r - kd[3:] * s.w
    f_e = team_wrench(P, s, a, alpha)
    # closed-form allocation
    fp = (f_prev_w @ s.R).reshape(-1)
    eps = P["epsilon"]
    wgt = 2 * eps / (1 + 2 * eps)
    G, Gp = P["G"], P["G_pinv"]
    f_b = Gp @ f_e + wgt * (fp - Gp @ (G @ fp))
    f_w = f_b.reshape(-1, 3) @ s.R.T
    # (17)-(20), all vehicles at once
    yaw = np.arctan2(s.R[1, 0], s.R[0, 0])
    z_v = s.R_v[:, :, 2]
    lam = np.maximum(np.sum(f_w * z_v, -1), 0.0)
    b3 = f_w / safe_norm(f_w)[:, None]
    b1c = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    b2 = cross(b3, b1c)
    b2 = b2 / safe_norm(b2)[:, None]
    b1 = cross(b2, b3)
    r_d = np.stack([b1, b2, b3], -1)
    rdt_r = np.swapaxes(r_d, -1, -2) @ s.R_v
    e_rv = 0.5 * vee(rdt_r - np.swapaxes(rdt_r, -1, -2))
    w_v = s.w_v
    u = -P["k_r"] * e_rv - P["k_omega"] * w_v + cross(w_v, P["v_inertia"] * w_v)
    # mixer with clipping
    t = np.concatenate([lam[:, None], u], -1) @ P["mixer_inv"].T
    lo, hi = P["rotor_min"], P["rotor_max"]
    n_sat = int(np.count_nonzero((t < lo) | (t > hi)))
    thrust = np.clip(t, lo, hi)
    att = rotation_angle(rdt_r) if with_att else None
    return thrust, f_w, f_e, n_sat, att


def margins(P, f, d, g: Grasp, eps=1e-9):
    """constraints.margins: chi (n, 8), <= 0 satisfied."""
    fn = safe_norm(f, eps)
    axial = np.sum(f * g.neutral[:, :, 2], -1)
    tau = cross(g.r_b, d)
    # frame^T d per vehicle
    d_c = np.einsum("nij,ni->nj", g.frame, d)
    tau_c = np.einsum("nij,ni->nj", g.frame, tau)
    pull = d_c[:, 2]
    press = P["k_m"] - pull
    return np.stack(
        [
            P["cos_gamma"] * fn - axial,
            fn - P["f_max"],
            P["f_min"] - fn,
            -pull - P["fragility"],
            safe_norm(d_c[:, :2], eps) - P["mu_s"] * press,
            pull - P["k_m"],
            np.abs(tau_c[:, 2]) - P["mu_t"] * press,
            safe_norm(tau_c[:, :2], eps) - P["r_d"] * press,
        ],
        -1,
    )


def applied_margins(P, s: State, thrust, qacc, g: Grasp):
    """chi on what was applied: produced thrust and the contact force from MuJoCo's qacc."""
    f_applied_w = np.sum(thrust, -1)[:, None] * s.R_v[:, :, 2]
    f_applied_b = f_applied_w @ s.R
    d_contact = f_applied_b - vehicle_load(P["v_mass"], s, qacc[0:3], qacc[3:6], g.r)
    return margins(P, f_applied_b, d_contact, g), f_applied_w, d_contact


# --------------------------------------------------------------------------- metrics


class Acc:
    """cooptele.sim.metrics.Accumulator in NumPy (float64 / Python int)."""

    def __init__(self):
        self.steps = 0
        self.sum_pos_err = 0.0
        self.sum_pos_err_sq = 0.0
        self.max_pos_err = 0.0
        self.max_att_err = 0.0
        self.violations = np.zeros(N_CHI, np.int64)
        self.worst_margin = np.full(N_CHI, -np.inf)
        self.sum_violation_sq = 0.0
        self.saturated_rotors = 0
        self.saturated_steps = 0
        self.max_rotor_thrust = 0.0
        self.alloc_not_converged = 0
        self.diverged_step = -1

    def update(self, ok, k, pos_err, att_err, chi, n_sat, rotor_max):
        if not ok:
            if self.diverged_step < 0:
                self.diverged_step = int(k)
            return
        self.steps += 1
        self.sum_pos_err += pos_err
        self.sum_pos_err_sq += pos_err**2
        self.max_pos_err = max(self.max_pos_err, pos_err)
        self.max_att_err = max(self.max_att_err, att_err)
        self.violations += np.any(chi > VIOLATION_TOL, axis=0)
        self.worst_margin = np.maximum(self.worst_margin, np.max(chi, axis=0))
        self.sum_violation_sq += float(np.sum(np.maximum(chi, 0.0) ** 2))
        self.saturated_rotors += n_sat
        self.saturated_steps += int(n_sat > 0)
        self.max_rotor_thrust = max(self.max_rotor_thrust, rotor_max)

    def finalize(self, t_control: float) -> dict:
        """metrics.finalize, as a dict keyed like cooptele.sim.metrics.Metrics."""
        steps = max(self.steps, 1)
        diverged = self.diverged_step >= 0
        return dict(
            max_position_error_m=self.max_pos_err,
            tracking_performance_m=self.sum_pos_err / steps,
            rms_position_error_m=np.sqrt(self.sum_pos_err_sq / steps),
            max_attitude_error_deg=np.rad2deg(self.max_att_err),
            violation_fraction=self.violations / steps,
            worst_margin=self.worst_margin.copy(),
            saturation_count=self.saturated_rotors,
            saturation_fraction=self.saturated_steps / steps,
            max_rotor_thrust_N=self.max_rotor_thrust,
            allocation_not_converged=self.alloc_not_converged,
            diverged=diverged,
            diverged_time_s=self.diverged_step * t_control if diverged else np.nan,
            flown_time_s=self.steps * t_control,
            loss_tracking=self.sum_pos_err_sq / steps,
            loss_violation=self.sum_violation_sq / steps,
        )


# --------------------------------------------------------------------------- one flight


def _state_size(model):
    return mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)


class Flyer:
    """One worker's engine: the nominal C model compiled once, re-targeted per sample."""

    def __init__(self, plan: Plan, stepper: str = "mj_step"):
        if stepper not in ("mj_step", "rollout"):
            raise ValueError(f"stepper must be 'mj_step' or 'rollout', got {stepper!r}")
        self.plan = plan
        self.stepper = stepper
        self.model = mujoco.MjModel.from_xml_string(plan.xml)
        self.data = mujoco.MjData(self.model)
        self.r_nom = nominal_grasp_r(plan)
        if stepper == "rollout":
            from mujoco import rollout

            self._rollout = rollout.Rollout(nthread=0)
            nq, nv = self.model.nq, self.model.nv
            # FULLPHYSICS = time, qpos, qvel, act, ...: offsets of qpos and qvel
            self._iq = slice(1, 1 + nq)
            self._iv = slice(1 + nq, 1 + nq + nv)
            self._state = np.zeros((1, plan.control_every, _state_size(self.model)))

    def close(self):
        if self.stepper == "rollout":
            self._rollout.close()

    def fly(self, offsets, record: bool = False):
        """Fly one sample: (metrics dict, log dict or None). ``offsets`` (n, 2) m."""
        plan, P = self.plan, self.plan.p
        g = true_grasp(plan, offsets)
        m, d = self.model, self.data
        set_contacts(m, plan, g)
        mujoco.mj_resetData(m, d)
        ce, dt = plan.control_every, plan.dt
        K = plan.ref_p.shape[0]
        s = State(d.qpos, d.qvel, g.neutral)
        f_prev = hover_allocation(P, s)
        acc = Acc()
        logs = {"qpos": [], "p": [], "thrust": [], "chi": [], "f_alloc": [], "pos_err": []} if record else None
        div = P["divergence_error"]
        ok = True
        if self.stepper == "rollout":
            state0 = np.empty((1, _state_size(m)))
            mujoco.mj_getState(m, d, state0[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
            ctrl = np.empty((1, ce, m.nu))
        for k in range(K):
            if not ok:
                acc.update(False, k, 0.0, 0.0, None, 0, 0.0)
                if record:
                    for key in logs:
                        logs[key].append(logs[key][-1])
                continue
            p_d, v_d = plan.ref_p[k], plan.ref_v[k]
            thrust, f_w, f_e, n_sat, att = control(P, self.r_nom, s, p_d, v_d, f_prev)
            if self.stepper == "mj_step":
                qpos0, qvel0 = d.qpos.copy(), d.qvel.copy()
                d.ctrl[:] = thrust.reshape(-1)
                mujoco.mj_step(m, d)
                qacc = d.qacc.copy()
                mujoco.mj_step(m, d, ce - 1)
                qpos1, qvel1 = d.qpos, d.qvel
            else:
                ctrl[0] = thrust.reshape(-1)
                self._rollout.rollout([m], [d], state0, ctrl, nstep=ce, state=self._state, skip_checks=True)
                st = self._state[0]
                qacc = (st[0, self._iv] - state0[0, self._iv]) / dt
                qpos1, qvel1 = st[-1, self._iq], st[-1, self._iv]
            chi, _, _ = applied_margins(P, s, thrust, qacc, g)
            e_p = p_d - s.p
            pos_err = float(np.sqrt(e_p @ e_p + 1e-18))
            att_err = float(rotation_angle(s.R))
            ok = bool(np.all(np.isfinite(qpos1)) and np.all(np.isfinite(qvel1)) and pos_err < div)
            acc.update(ok, k, pos_err, att_err, chi, n_sat, float(np.max(thrust)))
            if ok:
                f_prev = f_w
                if self.stepper == "rollout":
                    state0[0] = self._state[0, -1]
                s = State(qpos1, qvel1, g.neutral)
            elif self.stepper == "mj_step":  # freeze the sample at its last healthy state
                d.qpos[:], d.qvel[:] = qpos0, qvel0
            if record:
                logs["qpos"].append(np.array(qpos1 if ok else (qpos0 if self.stepper == "mj_step" else state0[0, self._iq])))
                logs["p"].append(s.p.copy())
                logs["thrust"].append(thrust)
                logs["chi"].append(chi)
                logs["f_alloc"].append(f_w)
                logs["pos_err"].append(pos_err)
        met = acc.finalize(dt * ce)
        if record:
            logs = {k: np.asarray(v) for k, v in logs.items()}
        return met, logs


# --------------------------------------------------------------------------- pools

_WORKER: Flyer | None = None


def _init_worker(plan: Plan, stepper: str):
    global _WORKER
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _WORKER = Flyer(plan, stepper)


def _fly_chunk(offsets_chunk):
    return [_WORKER.fly(o)[0] for o in offsets_chunk]


def _ping(_):
    return os.getpid()


def run_serial(plan: Plan, offsets, stepper="mj_step"):
    """Fly every sample (S, n, 2) in this process: (list of metrics, wall s)."""
    fl = Flyer(plan, stepper)
    t0 = time.perf_counter()
    out = [fl.fly(o)[0] for o in offsets]
    wall = time.perf_counter() - t0
    fl.close()
    return out, wall


def run_pool(plan: Plan, offsets, workers: int | None = None, kind: str = "process", stepper="mj_step"):
    """Fly every sample over ``workers`` processes (spawn) or threads.

    Returns (list of metrics dicts in sample order, wall seconds excluding the pool's
    start-up: each worker has built its model before the clock starts).
    """
    import concurrent.futures as cf
    import multiprocessing as mp
    import threading

    workers = workers or os.cpu_count()
    offsets = np.asarray(offsets, float)
    chunks = [c for c in np.array_split(offsets, workers) if len(c)]
    if kind == "process":
        ex = cf.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                                    initializer=_init_worker, initargs=(plan, stepper))  # fmt: skip
        list(ex.map(_ping, range(workers)))  # start every worker (and build its model)
        fn = _fly_chunk
    elif kind == "thread":
        local = threading.local()

        def fn(chunk):
            if not hasattr(local, "flyer"):
                local.flyer = Flyer(plan, stepper)
            return [local.flyer.fly(o)[0] for o in chunk]

        ex = cf.ThreadPoolExecutor(workers)
        list(ex.map(fn, [offsets[:0]] * workers))
    else:
        raise ValueError(f"kind must be 'process' or 'thread', got {kind!r}")
    try:
        t0 = time.perf_counter()
        res = list(ex.map(fn, chunks))
        wall = time.perf_counter() - t0
    finally:
        ex.shutdown()
    return [m for chunk in res for m in chunk], wall
