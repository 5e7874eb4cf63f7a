# Contact-offset Monte Carlo of the paper's mission reference: 4096 samples,
# each with its three true contacts offset up to 10 % of the barrel's size.
name: offsets_mc
base: ../paper.yaml
samples: 4096
seed: 0
chunk: 1024
lanes: 256
random:
  contacts.offsets: {disc: 0.10}
