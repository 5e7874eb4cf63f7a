# The variation weight epsilon of (15), with 10 % contact offsets (the same
# draws at every epsilon: common random numbers).
name: epsilon
base: ../paper.yaml
samples: 256
seed: 1
chunk: 1024
lanes: 256
grid:
  gains.epsilon: [0.0, 0.1, 0.3, 1.0, 3.0, 10.0]
random:
  contacts.offsets: {disc: 0.10}
timeseries:                  # downsampled time series: timeseries.parquet, one row per sample and kept step
  every: 10                  # control steps (0.1 s)
  fields: [p, pos_err, att_err, f_alloc]
