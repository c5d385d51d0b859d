# Training config (train.py). Override on the command line, e.g.
#   python train.py algo=segmentation algo.steps=200 output_dir=outputs/train/seg_quick
defaults:
  - algo: segmentation
  # The tasks and phases the RL baselines train on (the same group as evaluate.py's).
  - env: default
  - _self_

seed: 0
# Every simulator render a training command consumes counts against this (docs/design.md).
budget:
  sim_steps: 100000
# Checkpoints, metrics, images and logs go here; rerunning with the same dir resumes.
output_dir: outputs/train/${algo.name}
logger:
  backend: csv  # csv | tensorboard | "" (none)

hydra:
  job:
    chdir: false
  run:
    dir: outputs/hydra/${now:%Y-%m-%d}/${now:%H-%M-%S}
