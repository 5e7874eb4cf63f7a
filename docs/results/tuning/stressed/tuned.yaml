name: paper_tuned_stressed
precision: float64
object:
  shape: cylinder
  size:
  - 0.12
  - 0.3
  mass: 4.0
  inertia: null
vehicles:
  count: 3
  mass: 0.7
  inertia:
  - 0.005
  - 0.005
  - 0.009
  arm_length: 0.17
  rotor_radius: 0.06
  rotor_thrust:
  - 0.1
  - 7.0
  yaw_moment_coefficient: 0.016
  thrust:
  - 2.0
  - 24.0
  cone_half_angle_deg: 15.0
contacts:
  azimuths_deg: null
  azimuth0_deg: 0.0
  heights: 0.0
  tool_length: 0.25
  offset_fraction: 0.1
  offsets:
  - - 0.02584
    - 0.01434
  - - 0.01496
    - -0.00775
  - - -0.00246
    - -0.02427
  adhesion:
    k_m: 120.0
    mu_s: 0.6
    mu_t: 0.02
    disc_radius: 0.04
    fragility: 60.0
gains:
  kp:
  - 17.587340459986446
  - 21.855030335162347
  - 23.116960664375036
  - 53.704853205975915
  - 54.96632017416618
  - 13.465337912234002
  kd:
  - 6.110564207598287
  - 5.673119292563549
  - 8.006595246783723
  - 9.18502272219485
  - 9.807175384075876
  - 5.621020475831644
  epsilon: 0.7774020803303247
  k_r:
  - 3.0
  - 3.0
  - 1.0
  k_omega:
  - 0.2
  - 0.2
  - 0.12
allocation:
  solver: closed_form
rates:
  physics_dt: 0.001
  control_every: 10
initial:
  position:
  - 0.0
  - 0.0
  - 0.0
  yaw_deg: 0.0
reference:
  kind: detour
  waypoints:
  - - 0.0
    - 0.0
    - 0.0
  - - 0.6
    - -4.0
    - 0.0
  - - -4.2
    - -4.0
    - 0.0
  - - -7.0
    - 0.0
    - 0.0
  corner_radius: 1.0
  duration: 16.0
flight:
  duration: 6.0
  divergence_error: 3.0
master:
  model: omega.3
  mass: 0.2
  hand_mass: 0.3
  damping: 0.5
  coulomb: 0.05
  coulomb_vel: 0.001
  workspace_radius: 0.08
  workspace_half_height: 0.055
  wall_stiffness: 14500.0
  wall_damping: 60.0
  wall_smoothing: 0.0005
  force_limit: 12.0
  velocity_scale: 10.0
feedback:
  centring:
    enabled: true
    k_h:
    - 60.0
    - 60.0
    - 60.0
    b_h:
    - 2.0
    - 2.0
    - 2.0
    x_max: 0.04
  obstacle:
    enabled: true
    k_o: 0.1
    f_max: 4.0
    a_max: 1.0
  tracking:
    enabled: true
    k_1:
    - 6.0
    - 6.0
    - 6.0
    k_2:
    - 1.0
    - 1.0
    - 1.0
    sign: resist
environment:
  ground_z: -1.0
  boxes:
  - center:
    - -2.1
    - 0.0
    - 0.5
    size:
    - 3.0
    - 6.0
    - 3.0
  start:
  - 0.0
  - 0.0
  - 0.0
  target:
  - -7.0
  - 0.0
  - 0.0
  completion_radius: 0.12
  camera:
  - 1.0
  - -9.0
  - 2.0
  clearance_temperature: 0.05
  start_clearance: 0.02
operator:
  delay_ms:
    mean: 200.0
    std: 40.0
    low: 120.0
    high: 350.0
  k_arm:
    mean: 250.0
    std: 60.0
    low: 100.0
    high: 500.0
  b_arm:
    mean: 8.0
    std: 2.0
    low: 3.0
    high: 15.0
  tau_muscle:
    mean: 0.06
    std: 0.015
    low: 0.03
    high: 0.12
  motor_noise:
    mean: 0.3
    std: 0.1
    low: 0.0
    high: 0.8
  motor_tau:
    mean: 0.1
    std: 0.03
    low: 0.03
    high: 0.3
  percept_noise:
    mean: 0.01
    std: 0.004
    low: 0.0
    high: 0.025
  depth_factor:
    mean: 3.0
    std: 0.5
    low: 1.0
    high: 5.0
  percept_tau:
    mean: 1.5
    std: 0.4
    low: 0.5
    high: 3.0
  tau_pos:
    mean: 0.1
    std: 0.02
    low: 0.05
    high: 0.2
  tau_vel:
    mean: 0.4
    std: 0.1
    low: 0.15
    high: 0.8
  memory_tau:
    mean: 0.5
    std: 0.15
    low: 0.1
    high: 2.0
  hidden_drift:
    mean: 0.05
    std: 0.02
    low: 0.0
    high: 0.15
  cruise_speed:
    mean: 0.6
    std: 0.1
    low: 0.3
    high: 0.9
  lookahead:
    mean: 0.6
    std: 0.15
    low: 0.3
    high: 1.2
  slow_radius:
    mean: 0.8
    std: 0.2
    low: 0.4
    high: 1.5
  min_speed:
    mean: 0.05
    std: 0.015
    low: 0.02
    high: 0.1
  gain_belief:
    mean: 10.0
    std: 1.5
    low: 6.0
    high: 15.0
  speed_gain:
    mean: 1.0
    std: 0.3
    low: 0.2
    high: 2.0
  speed_leak:
    mean: 3.0
    std: 1.0
    low: 1.0
    high: 8.0
  reach:
    mean: 0.075
    std: 0.005
    low: 0.06
    high: 0.08
  spring_k:
    mean: 55.0
    std: 10.0
    low: 0.0
    high: 90.0
  spring_reach:
    mean: 0.04
    std: 0.008
    low: 0.01
    high: 0.08
  force_slow:
    mean: 3.0
    std: 1.0
    low: 1.0
    high: 6.0
  margin:
    mean: 0.9
    std: 0.25
    low: 0.45
    high: 1.6
  routes:
    over: 0.25
    left: 0.15
    right: 0.6
  buffer_len: 512
plant:
  seed: 0
  actuators:
    enabled: true
    time_constant: 0.03
    rate_limit: 100.0
    thrust_coefficient_std: 0.03
    delay: 0.005
  sensing:
    enabled: true
    source: mocap
    position_noise: null
    attitude_noise_deg: null
    latency: null
    max_acceleration: 3.0
    vehicle_attitude_noise_deg: 0.3
    gyro_noise: 0.01
  mismatch:
    enabled: true
    mass_std: 0.1
    inertia_std: 0.15
    com_offset_std: 0.005
  joints:
    enabled: true
    damping: 0.002
    friction: 0.01
    friction_speed: 0.05
channel:
  enabled: true
  delay: 0.01
  jitter: 0.005
  loss: 0.01
