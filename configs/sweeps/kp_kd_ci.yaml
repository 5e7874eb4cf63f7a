# CI-sized variant of kp_kd.yaml (a 2 x 2 corner of its 3 x 3 grid).
name: kp_kd_ci
base: ../paper.yaml
# The closed form: the CI variant tests the batch engine, not the allocation (tests/helpers.py, CLOSED_FORM).
overrides: {flight.duration: 1.0, allocation.solver: closed_form}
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
