# The speed target: 100,000 teleoperated missions of Sec. IV (30 s limit, feedback on,
# the constrained allocator, every plant effect on: configs/mission.yaml as it is),
# float32, 10 % contact offsets. `bash experiments/gpu.sh speed-100k` runs it cold, `speed-100k-warm` warm
# (docs/performance.md, "The command against the benchmark").
name: mission_100k
base: ../mission.yaml
overrides: {precision: float32}
mode: mission
time_limit: 30.0
samples: 100000
seed: 0
chunk: 50000
lanes: 50000
random:
  contacts.offsets: {disc: 0.10}
