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
  help:
    app_name: train.py
    template: |-
      train.py: train a part of the method, or a baseline, under one simulator-step budget.

      Usage: python train.py algo=NAME [key=value ...]; rerun with the same output_dir to resume.

      Groups (group=option):
        algo=segmentation      the learned segmenter (configs/algo/segmentation.yaml)
        algo=bc | bc_smoke     the imitation-trained semantic search (docs/search.md)
        algo=ppo | ppo_smoke   end-to-end recurrent PPO; env.map=true adds the semantic map,
                               algo.encoder=segmenter the shipped segmenter's frozen encoder
        algo=ppo_search | ppo_search_smoke   PPO on the semantic-search actions
        algo=sb3_ppo | sb3_ppo_smoke         stable-baselines3 PPO on RoomRearrange-v0
        env=default | easy     the tasks and phase lengths the baselines train on

      Options:
        budget.sim_steps=N     simulator steps the run may spend (default 100000)
        output_dir=DIR         checkpoints, metrics, curves, logs (default outputs/train/<algo>)
        logger.backend=csv     csv | tensorboard (pip install .[tensorboard]) | "" (none)
        seed=N                 the run's seed
        algo.KEY=VALUE         any option of configs/algo/<algo>.yaml (each is commented there)

      See README.md ("Usage") and docs/baselines.md.
  job:
    chdir: false
  run:
    dir: outputs/hydra/${now:%Y-%m-%d}/${now:%H-%M-%S}
