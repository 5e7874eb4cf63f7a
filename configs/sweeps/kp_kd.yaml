# A K_P x K_D grid of the pose controller (8): both 6-vectors scaled, 10 % offsets.
name: kp_kd
base: ../paper.yaml
samples: 128
seed: 2
chunk: 1024
lanes: 256
grid:
  gains.kp: {scale: [0.5, 1.0, 2.0]}
  gains.kd: {scale: [0.5, 1.0, 2.0]}
random:
  contacts.offsets: {disc: 0.10}
