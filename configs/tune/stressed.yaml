# The stressed case: the paper's team with joint cones of 15 deg (40 in the paper), a
# 4 kg object (2.4), 10 % contact offsets and the detour flown in 16 s (30), every plant
# effect on. The cones are exceeded in a third of the control steps at the paper's gains,
# so the softplus of the margins has signal and epsilon, the attitude gains and the
# position gains all act on it. Verified before tuning by hand-scaled gains on 16 samples
# (closed form, this flight): K_P of the position x2 halves the tracking error at the same
# violations; K_P of the attitude x1.3 cuts the cone's violated steps from 37 % to 16 % at
# the same tracking; x2 on either attitude or all gains diverges. The first 6 s of the
# flight (the acceleration along the first leg) and the closed-form allocation (15) keep a
# 1 000-sample validation within minutes on a 2-core CPU; the closed form meets the wrench
# whatever the cones say, so what the gains ask of the team shows in the margins (the
# constrained allocator would trade the cones against the wrench instead). With the cones
# of 10 deg of the plant study they are exceeded in 57-84 % of the steps at every scaling
# of K_P, K_D and epsilon tried, a need of the heavy object on offset contacts more than
# of the gains.
name: stressed
base: ../paper.yaml
overrides: {vehicles.cone_half_angle_deg: 15.0, object.mass: 4.0, contacts.offset_fraction: 0.1,
            reference.duration: 16.0, flight.duration: 6.0, allocation.solver: closed_form}
parameters:
  gains.kp: {bounds: [1.0, 200.0]}
  gains.kd: {bounds: [0.5, 100.0]}
  gains.epsilon: {bounds: [0.01, 100.0]}
objective:
  terms: {tracking: 1.0, unflown: 1.0, violation: 0.02, force_rate: 0.001, saturation: 0.01}
  aggregate: {kind: mean}
train: {samples: 16, seed: 0}
validation: {samples: 1000, seed: 1, lanes: 25}
horizon: {window: 1.0, placement: cycle}
optimizer: {name: adam, learning_rate: 0.05, schedule: cosine, steps: 40, clip_norm: 1.0}
checkpoint_every: 4
baseline: {methods: [random_search, cma_es], population: 8, sigma: 0.3}
