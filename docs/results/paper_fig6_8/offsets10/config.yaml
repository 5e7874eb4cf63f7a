name: paper
precision: float64
object:
  shape: cylinder
  size:
  - 0.12
  - 0.3
  mass: 2.4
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
  cone_half_angle_deg: 40.0
contacts:
  azimuths_deg: null
  azimuth0_deg: 0.0
  heights: 0.0
  tool_length: 0.25
  offset_fraction: 0.1
  offsets:
  - - 0.03
    - 0.0
  - - -0.0212
    - 0.0212
  - - 0.0
    - -0.03
  adhesion:
    k_m: 120.0
    mu_s: 0.6
    mu_t: 0.02
    disc_radius: 0.04
    fragility: 60.0
gains:
  kp:
  - 9.0
  - 9.0
  - 9.0
  - 25.0
  - 25.0
  - 25.0
  kd:
  - 6.0
  - 6.0
  - 6.0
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
  duration: 30.0
flight:
  duration: 32.0
  divergence_error: 3.0
