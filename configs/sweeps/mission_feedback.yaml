# The with/without-feedback study as a sweep on the batch engine: the
# teleoperated mission of Sec. IV, one surrogate operator per draw from the
# scenario's population, the same subjects and contact offsets with every
# feedback term on and off (common random numbers). `cooptele study` prints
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
    - {centring: {enabled: false}, obstacle: {enabled: false}, tracking: {enabled: false}}
random:
  contacts.offsets: {disc: 0.10}
