# CI-sized variant of mission.yaml: two operators, 0.3 s windows of a 0.6 s mission, two
# steps, two validation missions, no black-box baseline. The closed form (tests/helpers.py,
# CLOSED_FORM).
name: mission_ci
base: ../mission.yaml
mode: mission
time_limit: 0.6
overrides: {allocation.solver: closed_form}
parameters:
  gains.kp: {bounds: [1.0, 200.0]}
  gains.kd: {bounds: [0.5, 100.0]}
  feedback.tracking.k_1: {bounds: [0.1, 60.0]}
objective:
  terms: {tracking: 1.0, unflown: 1.0, distance: 0.1, clearance: 1.0}
  aggregate: {kind: cvar, level: 0.5}
train: {samples: 2, seed: 0}
validation: {samples: 2, seed: 1, lanes: 2}
horizon: {window: 0.3, placement: first}
optimizer: {name: adam, learning_rate: 0.05, steps: 2}
checkpoint_every: 1
baseline: null
