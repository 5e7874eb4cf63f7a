"""Surrogate human operators: a scripted hand on the haptic probe that flies the mission.

One subject is a pure ``(operator_init, operator_step)`` pair. Per 1 kHz tick:

1. **Camera** (:func:`camera_view`): one fixed camera; the team is visible when any of
   its points (object CoM, vehicles) has a line of sight not cut by a box.
2. **Perception**: the seen CoM plus an Ornstein-Uhlenbeck error whose size grows with
   the distance to the camera, larger along the viewing ray (monocular depth).
3. **Reaction delay**: the percept goes through a fixed-size ring buffer
   (:class:`DelayLine`, slot ``tick % N`` written at tick ``tick``) read
   ``round(delay/dt)`` ticks late.
4. **Estimate**: a 2nd-order visual tracker of position and velocity; while the team is
   hidden it dead-reckons, its velocity estimate moving to the one the subject predicts
   from the probe it feels (efference copy through its belief of the rate gain), and
   the position estimate random-walks (``hidden_drift``).
5. **Intent**: pure pursuit of a route (polyline start -> entry -> exit -> target around
   the box; over / left / right drawn per subject) with a look-ahead point, cruise
   speed and a slow-down near the target. The wanted team velocity becomes a wanted
   probe displacement through the subject's belief of the rate gain, plus a leaky
   integral of the perceived speed error (visual speed regulation), saturated smoothly
   at the reach (the device's travel), not cut off. The wanted speed falls as the
   unexpected force felt on the probe rises (haptic-aware slowing).
6. **Arm**: a first-order neuromuscular lag on the hand target, the arm impedance
   ``f_h = K_arm (x_hand - x_m) - B_arm x'_m`` and OU motor-noise force. The hand target
   carries a feed-forward of the subject's internal model of the device's centring
   spring, so the probe reaches the displacement aimed for against it.

The operator reads only the camera observation and the probe it holds (position and
velocity); nothing of the controller and nothing about whether feedback is on. Haptic
feedback reaches it only as the device force moving the probe against the arm, and as
the force the subject feels beyond the one its spring model expects. The
PRNG key is carried in the state and split the same way every tick, so a subject's
noise streams do not depend on the forces it meets.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from cooptele.master.device import ProbeState, clip_norm, safe_norm
from cooptele.master.feedback import sat
from cooptele.scenario.collision import Environment, line_of_sight
from cooptele.struct import pytree_dataclass, static_field

ROUTES = ("over", "left", "right")  # route index -> name; left = +y side, right = -y side
_HOLD_RADIUS = 0.1  # m; inside it the final-approach speed floor fades to zero
_FELT_TAU = 0.1  # s, low-pass of the felt force (the hand's force sense, not a twitch reflex)


# --------------------------------------------------------------------------- camera


@pytree_dataclass
class Observation:
    """What the single fixed camera shows at one tick.

    Attributes:
      position: (3,)  true object CoM (world, m); only used when ``visible``.
      visible: ()  bool, any team point in line of sight of the camera.
      camera: (3,)  camera position (world, m), for the distance-dependent noise.
    """

    position: jax.Array
    visible: jax.Array
    camera: jax.Array


def camera_view(
    env: Environment, position: jax.Array, points: jax.Array | None = None
) -> Observation:
    """Render the team for the operator: CoM ``position`` (3,), optional ``points`` (K, 3).

    The team counts as seen when the CoM or any of ``points`` (e.g. the vehicles) is not
    hidden by a box from ``env.camera`` (line-of-sight test; field of view unlimited).
    """
    pts = position[None] if points is None else jnp.concatenate([position[None], points], 0)
    return Observation(
        position=position, visible=jnp.any(line_of_sight(env.camera, pts, env)), camera=env.camera
    )


# --------------------------------------------------------------------------- delay line


@pytree_dataclass
class DelayLine:
    """Fixed-size ring buffer indexed by the tick (a pure (init, push/read) pair).

    Attributes:
      buffer: (N, D)  stored samples; tick t writes slot ``t % N``.
    """

    buffer: jax.Array


def delay_init(fill: jax.Array, length: int) -> DelayLine:
    """Ring buffer of ``length`` slots, all holding ``fill`` (D,)."""
    return DelayLine(buffer=jnp.tile(fill[None], (length, 1)))


def delay_step(line: DelayLine, sample: jax.Array, lag: jax.Array, tick, write=True) -> tuple[DelayLine, jax.Array]:
    """At tick ``tick`` (() int, counted from the line's start), write ``sample`` (D,) and
    read the one written ``lag`` ticks ago (0 = itself; before the start, the fill).

    ``lag`` () int is clipped to ``[0, N-1]``. ``write`` False leaves the line as it was.
    The slot written depends on the tick alone, not on the sample: under ``vmap`` with a
    shared tick the write is one in-place update of the batch's buffers, and the read is
    taken from the written buffer (an older slot, untouched by the write): read from the
    buffer before it, XLA copies the whole buffer in the loop each tick to keep both.
    Returns ``(line', delayed (D,))``.
    """
    n = line.buffer.shape[0]
    lag = jnp.clip(lag, 0, n - 1)
    slot = jnp.asarray(tick, jnp.int32) % n
    held = jax.lax.dynamic_index_in_dim(line.buffer, slot, keepdims=False)
    buf = jax.lax.dynamic_update_slice_in_dim(line.buffer, jnp.where(write, sample, held)[None], slot, axis=0)
    out = jnp.where(lag == 0, sample, buf[(slot - lag) % n])
    return DelayLine(buffer=buf), out


# --------------------------------------------------------------------------- subjects


@pytree_dataclass
class OperatorParams:
    """One subject (SI units).

    Attributes:
      delay: ()  visuomotor reaction delay, s.
      k_arm: ()  arm/grip stiffness holding the probe, N/m.
      b_arm: ()  arm/grip damping, N s/m.
      tau_muscle: ()  neuromuscular lag of the hand target, s.
      motor_noise: ()  stationary std of the OU motor-noise force (per axis), N.
      motor_tau: ()  correlation time of the motor noise, s.
      percept_noise: ()  perception error std per metre of camera distance (lateral), 1.
      depth_factor: ()  depth-error std / lateral-error std along the viewing ray, 1.
      percept_tau: ()  correlation time of the perception error, s.
      tau_pos: ()  position time constant of the visual tracker, s.
      tau_vel: ()  velocity time constant of the visual tracker, s.
      memory_tau: ()  while the team is hidden, time over which the velocity estimate
        moves from the last seen one to the one predicted from the felt probe, s.
      hidden_drift: ()  random-walk drift of the position estimate while hidden, m/sqrt(s).
      cruise_speed: ()  wanted team speed along the route, m/s.
      lookahead: ()  pursuit look-ahead along the route, m.
      slow_radius: ()  distance to target below which the wanted speed falls linearly, m.
      min_speed: ()  floor of the wanted speed in the final approach (fading to zero
        within 0.1 m of the target), m/s.
      gain_belief: ()  the subject's belief of the rate gain ``k_scale``, 1/s.
      speed_gain: ()  integral gain of the visual speed correction, 1/s.
      speed_leak: ()  leak time of that integral, s.
      reach: ()  probe displacement at which the aimed-for one saturates (smoothly), m.
      spring_k: ()  stiffness of the subject's internal model of the centring spring, N/m.
      spring_reach: ()  displacement where that model saturates, m.
      force_slow: ()  unexpected felt force that halves the wanted speed, N.
      route: ()  int, index into :data:`ROUTES`.
      waypoints: (K+1, 3)  route polyline from the start to the target (world, m).
      buffer_len: static int, ring-buffer slots (max delay = (buffer_len - 1) dt).
    """

    delay: jax.Array
    k_arm: jax.Array
    b_arm: jax.Array
    tau_muscle: jax.Array
    motor_noise: jax.Array
    motor_tau: jax.Array
    percept_noise: jax.Array
    depth_factor: jax.Array
    percept_tau: jax.Array
    tau_pos: jax.Array
    tau_vel: jax.Array
    memory_tau: jax.Array
    hidden_drift: jax.Array
    cruise_speed: jax.Array
    lookahead: jax.Array
    slow_radius: jax.Array
    min_speed: jax.Array
    gain_belief: jax.Array
    speed_gain: jax.Array
    speed_leak: jax.Array
    reach: jax.Array
    spring_k: jax.Array
    spring_reach: jax.Array
    force_slow: jax.Array
    route: jax.Array
    waypoints: jax.Array
    buffer_len: int = static_field(default=512)


@pytree_dataclass
class ParamDist:
    """Truncated normal ``N(mean, std^2)`` on ``[low, high]`` (std = 0: the clipped mean)."""

    mean: jax.Array
    std: jax.Array
    low: jax.Array
    high: jax.Array


# Scalar subject parameters drawn from the population, in OperatorParams order.
SUBJECT_FIELDS = (
    "delay", "k_arm", "b_arm", "tau_muscle", "motor_noise", "motor_tau", "percept_noise",
    "depth_factor", "percept_tau", "tau_pos", "tau_vel", "memory_tau", "hidden_drift",
    "cruise_speed",
    "lookahead", "slow_radius", "min_speed", "gain_belief", "speed_gain", "speed_leak", "reach",
    "spring_k", "spring_reach", "force_slow",
)  # fmt: skip


@pytree_dataclass
class OperatorPopulation:
    """Where subjects come from: one :class:`ParamDist` per scalar, routes and margins.

    Attributes:
      dists: dict name -> ParamDist for every name in :data:`SUBJECT_FIELDS`.
      margin: ParamDist  clearance the subject keeps from the box faces at the route
        corners (m, measured from the object CoM).
      route_logits: (R,)  log-probabilities of the routes of :data:`ROUTES`.
      route_base: (R, K+1, 3)  route polylines with zero margin (world, m).
      route_offset: (R, K+1, 3)  per-metre-of-margin displacement of each vertex.
      buffer_len: static int, ring-buffer slots given to every subject.
    """

    dists: dict
    margin: ParamDist
    route_logits: jax.Array
    route_base: jax.Array
    route_offset: jax.Array
    buffer_len: int = static_field(default=512)


def route_templates(env: Environment) -> tuple[jax.Array, jax.Array]:
    """Over / left (+y) / right (-y) polylines around the boxes' bounding box.

    Each route is start -> entry corner -> exit corner -> target (the mission flies along
    -x: start on the +x side of the box, target on the -x side). Returns the zero-margin
    vertices (3, 4, 3) and the displacement per metre of margin (3, 4, 3).
    """
    lo = jnp.min(env.box_center - env.box_half, axis=0)
    hi = jnp.max(env.box_center + env.box_half, axis=0)
    s, g = env.start, env.target
    zero = jnp.zeros(3, s.dtype)

    def route(entry, exit_, off_entry, off_exit):
        base = jnp.stack([s, entry, exit_, g])
        off = jnp.stack([zero, jnp.asarray(off_entry, s.dtype), jnp.asarray(off_exit, s.dtype), zero])
        return base, off

    over = route(
        jnp.array([hi[0], s[1], hi[2]]), jnp.array([lo[0], s[1], hi[2]]), [1, 0, 1], [-1, 0, 1]
    )
    left = route(
        jnp.array([hi[0], hi[1], s[2]]), jnp.array([lo[0], hi[1], s[2]]), [1, 1, 0], [-1, 1, 0]
    )
    right = route(
        jnp.array([hi[0], lo[1], s[2]]), jnp.array([lo[0], lo[1], s[2]]), [1, -1, 0], [-1, -1, 0]
    )
    base = jnp.stack([over[0], left[0], right[0]])
    off = jnp.stack([over[1], left[1], right[1]])
    return base, off


def _draw(d: ParamDist, key: jax.Array) -> jax.Array:
    pos = d.std > 0
    std = jnp.where(pos, d.std, 1.0)
    z = jax.random.truncated_normal(key, (d.low - d.mean) / std, (d.high - d.mean) / std, ())
    return jnp.where(pos, d.mean + std * z, jnp.clip(d.mean, d.low, d.high))


def _subject(pop: OperatorPopulation, values: dict, margin, route) -> OperatorParams:
    waypoints = pop.route_base[route] + margin * pop.route_offset[route]
    return OperatorParams(
        **values, route=route, waypoints=waypoints, buffer_len=pop.buffer_len
    )


def sample_subject(pop: OperatorPopulation, key: jax.Array) -> OperatorParams:
    """Draw one subject from the population (vmap over keys for a cohort)."""
    keys = jax.random.split(key, len(SUBJECT_FIELDS) + 2)
    values = {n: _draw(pop.dists[n], k) for n, k in zip(SUBJECT_FIELDS, keys[:-2])}
    margin = _draw(pop.margin, keys[-2])
    route = jax.random.categorical(keys[-1], pop.route_logits).astype(jnp.int32)
    return _subject(pop, values, margin, route)


def mean_subject(pop: OperatorPopulation, route: int | None = None) -> OperatorParams:
    """The population's typical subject: every mean (clipped) and the likeliest route."""

    def mean(d):
        return jnp.clip(d.mean, d.low, d.high)

    values = {n: mean(pop.dists[n]) for n in SUBJECT_FIELDS}
    r = jnp.argmax(pop.route_logits) if route is None else route
    return _subject(pop, values, mean(pop.margin), jnp.asarray(r, jnp.int32))


# --------------------------------------------------------------------------- operator


@pytree_dataclass
class OperatorState:
    """Everything a subject carries between ticks.

    Attributes:
      key: PRNG key, split once per tick.
      delay: DelayLine of percepts ``[y (3), visible]`` (N, 4).
      percept_err: (3,)  unit-variance OU perception error.
      motor: (3,)  OU motor-noise force, N.
      p_hat: (3,)  estimated team position, m.
      v_hat: (3,)  estimated team velocity, m/s.
      segment: ()  int, current route segment (monotone).
      speed_int: (3,)  leaky integral of the speed correction (probe displacement), m.
      hand: (3,)  neuromuscularly filtered hand target (probe frame), m.
      felt: (3,)  low-passed force on the probe beyond the one the spring model expects, N.
    """

    key: jax.Array
    delay: DelayLine
    percept_err: jax.Array
    motor: jax.Array
    p_hat: jax.Array
    v_hat: jax.Array
    segment: jax.Array
    speed_int: jax.Array
    hand: jax.Array
    felt: jax.Array


def operator_init(params: OperatorParams, key: jax.Array) -> OperatorState:
    """A subject at rest with the team seen at the route start, percepts buffered so.

    The perception error and the motor noise start from their stationary distributions.
    """
    start = params.waypoints[0]
    dtype = start.dtype
    zeros = jnp.zeros(3, dtype)
    fill = jnp.concatenate([start, jnp.ones(1, dtype)])
    key, k_percept, k_motor = jax.random.split(key, 3)
    return OperatorState(
        key=key,
        delay=delay_init(fill, params.buffer_len),
        percept_err=jax.random.normal(k_percept, (3,), dtype),
        motor=params.motor_noise * jax.random.normal(k_motor, (3,), dtype),
        p_hat=start,
        v_hat=zeros,
        segment=jnp.zeros((), jnp.int32),
        speed_int=zeros,
        hand=zeros,
        felt=zeros,
    )


def soft_clip(v: jax.Array, r: jax.Array) -> jax.Array:
    """``v`` (3,) with its norm mapped through ``r tanh(|v|/r)``: linear near 0, never
    beyond ``r``, smooth (a saturating reach rather than a cut-off)."""
    n = safe_norm(v)
    return v * (r * jnp.tanh(n / r) / jnp.maximum(n, 1e-12))


def _spring_model(params: OperatorParams, x: jax.Array) -> jax.Array:
    """The force (3,) N the subject expects the centring spring to push back with at
    probe displacement ``x``: its internal model of (22)-(23), stiffness and saturation."""
    return -params.spring_k * sat(x, params.spring_reach)


def _ou(x: jax.Array, tau: jax.Array, sigma: jax.Array, xi: jax.Array, dt: float) -> jax.Array:
    """Exact-discretised Ornstein-Uhlenbeck step with stationary std ``sigma``."""
    a = jnp.exp(-dt / tau)
    return a * x + sigma * jnp.sqrt(1.0 - a * a) * xi


def _segment_projection(a, b, p):
    """Parameter t in [0, 1] and distance of ``p`` to segment a-b (all (3,))."""
    ab = b - a
    t = jnp.clip(jnp.dot(p - a, ab) / jnp.maximum(jnp.dot(ab, ab), 1e-12), 0.0, 1.0)
    return t, safe_norm(p - (a + t * ab))


def route_carrot(
    waypoints: jax.Array, segment: jax.Array, p: jax.Array, lookahead: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Advance the route segment and return ``(segment', carrot (3,))`` for position ``p``.

    The segment index moves on when ``p`` has passed the end of the current segment or
    lies closer to the next one; the carrot is the route point ``lookahead`` metres of
    arc length beyond ``p``'s projection (the target once within reach).
    """
    a, b = waypoints[:-1], waypoints[1:]  # (S, 3)
    n_seg = a.shape[0]
    t_all, dist_all = jax.vmap(_segment_projection, in_axes=(0, 0, None))(a, b, p)
    nxt = jnp.minimum(segment + 1, n_seg - 1)
    move = (segment < n_seg - 1) & ((t_all[segment] >= 1.0) | (dist_all[nxt] < dist_all[segment]))
    segment = jnp.where(move, nxt, segment)
    lengths = safe_norm(b - a)
    cum = jnp.concatenate([jnp.zeros(1, lengths.dtype), jnp.cumsum(lengths)])  # (S+1,)
    s = cum[segment] + t_all[segment] * lengths[segment] + lookahead
    s = jnp.minimum(s, cum[-1])
    j = jnp.clip(jnp.sum(cum[1:-1] <= s), 0, n_seg - 1)
    frac = (s - cum[j]) / jnp.maximum(lengths[j], 1e-12)
    return segment, a[j] + frac * (b[j] - a[j])


def operator_step(
    params: OperatorParams,
    state: OperatorState,
    observation: Observation,
    probe: ProbeState,
    dt: float,
    tick,
    write=True,
) -> tuple[OperatorState, jax.Array]:
    """One tick of the subject. Returns ``(state', f_h (3,) N)`` on the probe.

    Args:
      observation: what the camera shows now (:func:`camera_view`).
      probe: the probe's position (m) and velocity (m/s) as felt by the hand.
      dt: tick, s (1e-3).
      tick: () int, this tick's index from the subject's start (:func:`operator_init`),
        the slot of its percept delay line.
      write: () bool, False for a finished sample: its percept delay line is left as it
        was (the caller keeps the rest of its state), one slot written either way.
    """
    key, k_percept, k_motor, k_drift = jax.random.split(state.key, 4)
    dtype = state.p_hat.dtype

    # Perception: distance-scaled OU error, stretched along the viewing ray.
    err = _ou(state.percept_err, params.percept_tau, 1.0, jax.random.normal(k_percept, (3,), dtype), dt)
    ray = observation.position - observation.camera
    dist = safe_norm(ray)
    u = ray / jnp.maximum(dist, 1e-9)
    shaped = err + (params.depth_factor - 1.0) * jnp.dot(err, u) * u
    y = observation.position + params.percept_noise * dist * shaped
    vis_now = observation.visible.astype(dtype)

    # Reaction delay.
    lag = jnp.round(params.delay / dt).astype(jnp.int32)
    line, late = delay_step(state.delay, jnp.concatenate([y, vis_now[None]]), lag, tick, write)
    y_late, seen = late[:3], late[3] > 0.5

    # Visual tracker while seen; while hidden, dead-reckoning on the velocity predicted
    # from the felt probe (efference copy through the believed rate gain), with drift.
    e = jnp.where(seen, y_late - state.p_hat, 0.0)
    drift = jnp.where(seen, 0.0, params.hidden_drift * jnp.sqrt(dt))
    p_hat = state.p_hat + dt * (state.v_hat + e / params.tau_pos) + drift * jax.random.normal(
        k_drift, (3,), dtype
    )
    v_eff = params.gain_belief * probe.x
    blend = 1.0 - jnp.exp(-dt / params.memory_tau)
    v_hat = jnp.where(
        seen,
        state.v_hat + dt * e / (params.tau_pos * params.tau_vel),
        state.v_hat + blend * (v_eff - state.v_hat),
    )

    # Intent: pursue the route, slow down near the target.
    segment, carrot = route_carrot(params.waypoints, state.segment, p_hat, params.lookahead)
    to_carrot = carrot - p_hat
    heading = to_carrot / jnp.maximum(safe_norm(to_carrot), 1e-9)
    d_target = safe_norm(params.waypoints[-1] - p_hat)
    speed = jnp.minimum(params.cruise_speed * d_target / params.slow_radius, params.cruise_speed)
    speed = jnp.maximum(speed, params.min_speed * jnp.minimum(d_target / _HOLD_RADIUS, 1.0))
    speed = speed / (1.0 + safe_norm(state.felt) / params.force_slow)  # haptic-aware slowing
    v_want = speed * heading
    c = 1.0 / params.gain_belief
    speed_int = state.speed_int * jnp.exp(-dt / params.speed_leak) + jnp.where(
        seen, dt * params.speed_gain * c * (v_want - v_hat), 0.0
    )
    speed_int = clip_norm(speed_int, params.reach)  # anti-windup of the integral
    target = soft_clip(c * v_want + speed_int, params.reach)
    # Feed-forward of the internal spring model: the hand aims beyond the target by the
    # deflection the arm's stiffness needs to hold the expected spring force there.
    target = target - _spring_model(params, target) / params.k_arm

    # Arm: neuromuscular lag, impedance, motor noise.
    hand = state.hand + (dt / params.tau_muscle) * (target - state.hand)
    motor = _ou(
        state.motor, params.motor_tau, params.motor_noise, jax.random.normal(k_motor, (3,), dtype), dt
    )
    f_arm = params.k_arm * (hand - probe.x) - params.b_arm * probe.v
    f_h = f_arm + motor
    # What the hand feels beyond its spring model: the device force balancing the arm's
    # (-f_arm, the probe's inertia neglected) minus the expected spring force.
    unexpected = -f_arm - _spring_model(params, probe.x)
    felt = state.felt + (dt / _FELT_TAU) * (unexpected - state.felt)
    new = OperatorState(
        key=key,
        delay=line,
        percept_err=err,
        motor=motor,
        p_hat=p_hat,
        v_hat=v_hat,
        segment=segment,
        speed_int=speed_int,
        hand=hand,
        felt=felt,
    )
    return new, f_h

