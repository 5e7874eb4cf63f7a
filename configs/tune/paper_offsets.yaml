# The paper's scripted flight (configs/paper.yaml: the detour around the box, every plant
# effect on, the constrained allocator) over 10 % contact offsets: K_P, K_D (12 entries)
# and epsilon tuned for the tail of the tracking error (CVaR of the worst 20 % of the team's
# contact draws), with the smooth margins and the allocation's force variation holding the
# gains from inflating (docs/modeling.md, "The gain tuner").
name: paper_offsets
base: ../paper.yaml
parameters:
  gains.kp: {bounds: [1.0, 200.0]}
  gains.kd: {bounds: [0.5, 100.0]}
  gains.epsilon: {bounds: [0.01, 100.0]}
objective:
  terms: {tracking: 1.0, unflown: 1.0, violation: 0.01, force_rate: 0.001, saturation: 0.01}
  aggregate: {kind: cvar, level: 0.8}
train: {samples: 32, seed: 0}
validation: {samples: 1000, seed: 1, lanes: 16}
horizon: {window: 2.0, placement: cycle}
optimizer: {name: adam, learning_rate: 0.05, schedule: cosine, steps: 48, clip_norm: 1.0}
checkpoint_every: 4
baseline: {methods: [random_search, cma_es], population: 8, sigma: 0.3}
