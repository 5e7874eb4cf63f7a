# The teleoperated mission of Sec. IV (configs/mission.yaml) over the surrogate-operator
# population and 10 % contact offsets: the slave's K_P, K_D, epsilon and the tracking
# feedback K_1 of (26) tuned for tracking, clearance and progress to the target. The
# mission's gradient changes sign with the horizon, so the windows are placed at random
# along the first 30 s (a different window each step; their starts are reached by flying
# without gradient) rather than always from t = 0.
name: mission_operators
base: ../mission.yaml
mode: mission
time_limit: 60.0
parameters:
  gains.kp: {bounds: [1.0, 200.0]}
  gains.kd: {bounds: [0.5, 100.0]}
  gains.epsilon: {bounds: [0.01, 100.0]}
  feedback.tracking.k_1: {bounds: [0.1, 60.0]}
objective:
  terms: {tracking: 1.0, unflown: 1.0, clearance: 1.0, distance: 0.01, force_rate: 0.001, violation: 0.01}
  aggregate: {kind: cvar, level: 0.8}
train: {samples: 32, seed: 0}
validation: {samples: 1000, seed: 1, lanes: 16}
horizon: {window: 2.0, placement: random, span: 30.0}
optimizer: {name: adam, learning_rate: 0.03, schedule: cosine, steps: 48, clip_norm: 1.0}
checkpoint_every: 4
baseline: {methods: [random_search, cma_es], population: 8, sigma: 0.3}
