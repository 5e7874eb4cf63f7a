# The mission of Sec. IV of the paper: three 0.7 kg quadrotors carry a 2.4 kg
# barrel (cylinder 0.30 m high, 0.24 m across) from (0,0,0) around the
# 3 x 6 x 3 m box at (-2,0,0) to (-7,0,0). Team radius (circumscribed, rotors
# included) 0.60 m = 0.12 (barrel) + 0.25 (tool) + 0.17 (arm) + 0.06 (rotor).
# Values the paper does not give are ours; docs/modeling.md says why.
name: paper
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
  # The true contacts of the paper's typical trial (Figs. 6-8): one draw of 10 %
  # offsets (m, tangential arc and vertical; 98 %, 56 % and 81 % of the 3 cm bound),
  # cooptele.model.geometry.sample_offsets(jax.random.key(0), 3, 0.10 * 0.30) in
  # float64, rounded to 0.01 mm: what `cooptele fly --offsets random --seed 0` draws.
  # The controllers know only the nominal grasp. Nominal contacts: --offsets nominal
  # (fly) or --set contacts.offsets=null (any command, and with another vehicles.count).
  offsets: [[0.02584, 0.01434], [0.01496, -0.00775], [-0.00246, -0.02427]]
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
  duration: 32.0
