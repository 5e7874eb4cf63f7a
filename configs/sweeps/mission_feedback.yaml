# The with/without-feedback study as a sweep on the batch engine: the
# teleoperated mission of Sec. IV, one surrogate operator per draw from the
# scenario's population, the same subjects and contact offsets with feedback
# on and off (the information forces (24)-(26) off, the device's centring spring
# kept: docs/modeling.md, "The study's arms"; common random numbers). `cooptele study` prints
# the table beside the paper's Table I; this sweep gives the per-sample rows
# and per-point summaries of the engine (chunked, sharded, resumable).
name: mission_feedback
base: ../mission.yaml
mode: mission
time_limit: 60.0
samples: 1000
seed: 0
chunk: 1000
lanes: 250
grid:
  feedback:                      # a mapping merges into the section it names
    - {centring: {enabled: true}, obstacle: {enabled: true}, tracking: {enabled: true}}
    - {centring: {enabled: true}, obstacle: {enabled: false}, tracking: {enabled: false}}  # off: the information forces
random:
  contacts.offsets: {disc: 0.10}
