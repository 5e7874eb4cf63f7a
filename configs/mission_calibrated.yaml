# The mission with its operator population fitted to the paper's feedback-off arm (Table I)
# by the method of simulated moments (experiments/calibrate_operators.py):
#   python -m experiments.calibrate_operators --config configs/mission.yaml --design 128 --subjects 64 --refine 64 --refine-subjects 128 --chunk 8192 --lanes 8192 --set precision=float32 --out /tmp/cal --scenario-out /root/out/mission_calibrated.yaml
# Fitted: cruise_speed = 0.8548, margin = 0.7786, delay_ms = 200.6, percept_noise = 0.006016, hidden_drift = 0.1262, motor_noise = 0.5258, route_right = 0.6347, slave_bandwidth = 0.6765 (distance 24.6).
name: mission_calibrated
precision: float32
object:
  shape: cylinder
  size:
  - 0.12
  - 0.3
  mass: 2.4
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
  cone_half_angle_deg: 40
contacts:
  azimuth0_deg: 0
  heights: 0.0
  tool_length: 0.25
  offset_fraction: 0.1
  adhesion:
    k_m: 120.0
    mu_s: 0.6
    mu_t: 0.02
    disc_radius: 0.04
    fragility: 60.0
gains:
  kp:
  - 4.1192966000613485
  - 4.1192966000613485
  - 4.1192966000613485
  - 25.0
  - 25.0
  - 25.0
  kd:
  - 4.059210070967675
  - 4.059210070967675
  - 4.059210070967675
  - 10.0
  - 10.0
  - 10.0
  epsilon: 1.0
  k_r:
  - 3.0
  - 3.0
  - 1.0
  k_omega:
  - 0.2
  - 0.2
  - 0.12
allocation:
  solver: ipm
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
  - - 0
    - 0
    - 0
  - - 0.6
    - -4.0
    - 0
  - - -4.2
    - -4.0
    - 0
  - - -7
    - 0
    - 0
  corner_radius: 1.0
  duration: 30.0
flight:
  duration: 60.0
master:
  velocity_scale: 10.0
  force_limit: 12.0
feedback:
  centring:
    enabled: true
    k_h:
    - 60
    - 60
    - 60
    b_h:
    - 2
    - 2
    - 2
    x_max: 0.04
  obstacle:
    enabled: true
    k_o: 0.1
    f_max: 4.0
    a_max: 1.0
  tracking:
    enabled: true
    k_1:
    - 6
    - 6
    - 6
    k_2:
    - 1
    - 1
    - 1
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
operator:
  delay_ms:
    mean: 200.5764326825738
    std: 40.11528653651476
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
    mean: 0.5258445544168353
    std: 0.17528151813894513
    low: 0.0
    high: 0.8
  motor_tau:
    mean: 0.1
    std: 0.03
    low: 0.03
    high: 0.3
  percept_noise:
    mean: 0.006015897626057267
    std: 0.002406359050422907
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
    mean: 0.12619378357194364
    std: 0.05047751342877745
    low: 0.0
    high: 0.15
  cruise_speed:
    mean: 0.8547891789115966
    std: 0.14246486315193277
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
    mean: 0.7786125337705017
    std: 0.21628125938069492
    low: 0.45
    high: 1.6
  routes:
    over: 0.22829133918276054
    left: 0.1369748035096563
    right: 0.6347338573075831
  buffer_len: 512
