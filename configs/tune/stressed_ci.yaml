# CI-sized variant of stressed.yaml (the cones exceeded, a heavier object): two samples,
# 0.3 s windows, two steps, four validation flights. The closed form, as paper_offsets_ci.yaml,
# whose compiled programs it shares.
name: stressed_ci
base: ../paper.yaml
overrides: {vehicles.cone_half_angle_deg: 10.0, object.mass: 4.0, contacts.offset_fraction: 0.1,
            reference.duration: 16.0, flight.duration: 0.6, allocation.solver: closed_form}
parameters:
  gains.kp: {bounds: [1.0, 200.0]}
  gains.kd: {bounds: [0.5, 100.0]}
  gains.epsilon: {bounds: [0.01, 100.0]}
objective:
  terms: {tracking: 1.0, unflown: 1.0, violation: 0.05, force_rate: 0.001}
  aggregate: {kind: mean}
train: {samples: 2, seed: 0}
validation: {samples: 4, seed: 1, lanes: 2}
horizon: {window: 0.3, placement: cycle}
optimizer: {name: adam, learning_rate: 0.05, steps: 2}
checkpoint_every: 1
baseline: {methods: [random_search, cma_es], population: 2, sigma: 0.3}
