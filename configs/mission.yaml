# The teleoperated mission of Sec. IV: configs/paper.yaml plus a 60 s mission
# time limit and the master side written out (all values = the schema defaults),
# without paper.yaml's explicit contact offsets: nominal contacts, or a draw per
# subject (`cooptele mission --seed`, `cooptele study`, mission sweeps).
name: mission
precision: float64
object:
  shape: cylinder
  size: [0.12, 0.30]        # m: radius, height
  mass: 2.4                 # kg
vehicles:
  count: 3
  mass: 0.7                 # kg, adhesive tool included
  inertia: [0.005, 0.005, 0.009]
  arm_length: 0.17          # m
  rotor_radius: 0.06        # m (5-inch propellers)
  rotor_thrust: [0.1, 7.0]  # N per rotor
  yaw_moment_coefficient: 0.016  # m
  thrust: [2.0, 24.0]       # N, f_p^min, f_p^max of (10)
  cone_half_angle_deg: 40   # gamma of (9)
contacts:
  azimuth0_deg: 0           # contacts evenly spaced on the barrel's side ...
  heights: 0.0              # ... at the height of its CoM
  tool_length: 0.25         # m, along the outward normal
  offset_fraction: 0.10     # "up to 10 % uncertainty (with respect to the object size)"
  adhesion:
    k_m: 120.0              # N: 80 mm suction cup at -25 kPa
    mu_s: 0.6
    mu_t: 0.02              # m
    disc_radius: 0.04       # m
    fragility: 60.0         # N
gains:
  kp: [9, 9, 9, 25, 25, 25]
  kd: [6, 6, 6, 10, 10, 10]
  epsilon: 1.0
  k_r: [3.0, 3.0, 1.0]        # N m/rad: 20 rad/s roll/pitch loop at 100 Hz
  k_omega: [0.2, 0.2, 0.12]   # N m s/rad
allocation:
  solver: ipm
rates:
  physics_dt: 0.001         # s, 1 kHz
  control_every: 10         # control and allocation at 100 Hz
initial:
  position: [0.0, 0.0, 0.0]
  yaw_deg: 0.0
reference:
  kind: detour
  waypoints: [[0, 0, 0], [0.6, -4.0, 0], [-4.2, -4.0, 0], [-7, 0, 0]]
  corner_radius: 1.0
  duration: 30.0
flight:
  duration: 60.0            # s, mission time limit (scripted flights use 32 s)
master:                     # Force Dimension omega.3, eq. (7)
  velocity_scale: 10.0      # 1/s, rate control v_d = k x_m
  force_limit: 12.0         # N
feedback:                   # (21)-(26), each term switchable
  centring: {enabled: true, k_h: [60, 60, 60], b_h: [2, 2, 2], x_max: 0.04}
  obstacle: {enabled: true, k_o: 0.1, f_max: 4.0, a_max: 1.0}
  tracking: {enabled: true, k_1: [6, 6, 6], k_2: [1, 1, 1], sign: resist}
environment:
  ground_z: -1.0
  boxes: [{center: [-2.1, 0.0, 0.5], size: [3.0, 6.0, 3.0]}]   # on the ground, face 0.6 m from the start
  start: [0.0, 0.0, 0.0]
  target: [-7.0, 0.0, 0.0]
  completion_radius: 0.12
  camera: [1.0, -9.0, 2.0]
operator: {}                # surrogate population: the schema defaults (master_schema.OperatorConfig)
