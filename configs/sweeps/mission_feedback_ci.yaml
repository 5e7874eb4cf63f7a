# CI-sized variant of mission_feedback.yaml (0.5 s missions).
name: mission_feedback_ci
base: ../mission.yaml
mode: mission
# The closed form: the CI variant tests the batch engine, not the allocation (tests/helpers.py, CLOSED_FORM).
overrides: {allocation.solver: closed_form}
time_limit: 0.5
samples: 2
seed: 0
chunk: 2
lanes: 2
grid:
  feedback:
    - {centring: {enabled: true}, obstacle: {enabled: true}, tracking: {enabled: true}}
    - {centring: {enabled: true}, obstacle: {enabled: false}, tracking: {enabled: false}}  # off: the information forces
random:
  contacts.offsets: {disc: 0.10}
