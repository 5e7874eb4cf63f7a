# CI-sized variant of paper_offsets.yaml: two samples, 0.3 s windows over a 0.6 s flight,
# two steps, four validation flights, a small black-box budget. The closed form: the CI
# variants test the tuner's plumbing, not the allocation (tests/helpers.py, CLOSED_FORM).
# Shares every compiled program with stressed_ci.yaml (same shapes; the rest are arguments).
name: paper_offsets_ci
base: ../paper.yaml
overrides: {flight.duration: 0.6, allocation.solver: closed_form}
parameters:
  gains.kp: {bounds: [1.0, 200.0]}
  gains.kd: {bounds: [0.5, 100.0]}
  gains.epsilon: {bounds: [0.01, 100.0]}
objective:
  terms: {tracking: 1.0, unflown: 1.0, violation: 0.01, force_rate: 0.001}
  aggregate: {kind: mean}
train: {samples: 2, seed: 0}
validation: {samples: 4, seed: 1, lanes: 2}
horizon: {window: 0.3, placement: cycle}
optimizer: {name: adam, learning_rate: 0.05, steps: 2}
checkpoint_every: 1
baseline: {methods: [random_search, cma_es], population: 2, sigma: 0.3, gradient_cost: 3.0}
