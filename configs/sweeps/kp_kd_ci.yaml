# CI-sized variant of kp_kd.yaml (a 2 x 2 corner of its 3 x 3 grid).
name: kp_kd_ci
base: ../paper.yaml
overrides: {flight.duration: 1.0}
samples: 2
seed: 2
chunk: 8
lanes: 2
grid:
  gains.kp: {scale: [0.5, 2.0]}
  gains.kd: {scale: [0.5, 2.0]}
random:
  contacts.offsets: {disc: 0.10}
timeseries:                  # downsampled time series: timeseries.parquet, one row per sample and kept step
  every: 25
  fields: [p, pos_err]
