# CI-sized variant of offsets_mc.yaml: contact-offset Monte Carlo, short flight.
name: offsets_ci
base: ../paper.yaml
# The closed form: the CI variant tests the batch engine, not the allocation (tests/helpers.py, CLOSED_FORM).
overrides: {flight.duration: 1.0, allocation.solver: closed_form}
samples: 12
seed: 0
chunk: 4
lanes: 2
random:
  contacts.offsets: {disc: 0.10}
