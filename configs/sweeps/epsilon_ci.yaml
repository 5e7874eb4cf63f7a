# CI-sized variant of epsilon.yaml.
# draws at every epsilon: common random numbers).
name: epsilon_ci
base: ../paper.yaml
overrides: {flight.duration: 1.0}
samples: 2
seed: 1
chunk: 8
lanes: 2
grid:
  gains.epsilon: [0.0, 0.1, 0.3, 1.0, 3.0, 10.0]
random:
  contacts.offsets: {disc: 0.10}
timeseries:                  # downsampled time series: timeseries.parquet, one row per sample and kept step
  every: 10                  # control steps (0.1 s)
  fields: [p, pos_err, att_err, f_alloc]
