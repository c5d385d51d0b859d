# Evaluation config (evaluate.py). Override on the command line, e.g.
#   python evaluate.py agent=random split=val episodes=100 output_dir=outputs/eval/my_run
defaults:
  - agent: expert
  - env: default
  # Used by agent=mass only: its segmenter (gt | learned) and search
  # (random | frontier | learned | oracle).
  - perception: gt
  - search: frontier
  # Where episodes run: local (worker processes here; launcher.workers=N|auto), or ray
  # (Ray actors: a local Ray, or a cluster's at launcher.address; docs/scaling.md).
  - launcher: local
  # experiment=NAME: one of the paper's experiments (configs/experiment/NAME.yaml) instead
  # of one configuration; every other override on the command line applies to all its rows.
  - experiment: null
  - _self_

# Which benchmark split to run: train | val | test, or tune (train tasks set aside for tuning).
split: val
# Run the first N episodes of the split, in its canonical order.
episodes: 100
# split=custom: a task set of your own (envs.custom_tasks), every room type x scene seed x
# episode index in that order, all of it unless episodes= is smaller. Records and resumes go
# by its name. Seeds 0-29 are the canonical splits' scenes (train 0-19): fresh ones from 30.
tasks:
  name: custom
  scene_seeds: null
  room_types: null
  episode_indices: null
# Draw each episode of agent=mass into output_dir/figures/ (maps, instances, disagreements
# beside the true changes, metrics).
figures: false
# Film each episode into output_dir/videos/<episode>.mp4: RGB and depth, and for agent=mass
# the map as it grows (a frame per step; about doubles an episode's time).
video: false
# experiment=NAME's episodes per split: small 20, medium 200, full all, or a number N
# (docs/experiments.md).
scale: small
# torch threads per op (1: agents run many small ops, more threads only thrash).
threads: 1
# Global seed; agents with randomness derive their per-episode seeds from it.
seed: 0
# episodes.jsonl and summary.json go here; rerunning with the same dir resumes.
output_dir: outputs/eval/${agent.name}_${split}

hydra:
  help:
    app_name: evaluate.py
    template: |-
      evaluate.py: run an agent on benchmark episodes and write their RoomR metrics.

      Usage: python evaluate.py agent=NAME [key=value ...]; rerun with the same output_dir to resume.

      Groups (group=option):
        agent=expert | random | mass | ppo | sb3_ppo   who acts (configs/agent/<name>.yaml)
        perception=gt | learned                        agent=mass's segmenter
        search=random | frontier | learned | oracle    agent=mass's semantic search
        env=default | easy                             image size, phases, task subset
        launcher=local | ray                           where episodes run (worker processes here, Ray actors)

      Options:
        split=train|val|test   the split (default val)
        split=tune             the 200 train tasks set aside for tuning (envs.tuning_tasks)
        split=custom tasks.scene_seeds=[100,101] [tasks.room_types=[bedroom]]
          [tasks.episode_indices=[0,1]] [tasks.name=mine]   a task set of your own
        episodes=N             the first N episodes of the split, in its canonical order
        output_dir=DIR         episodes.jsonl and summary.json (default outputs/eval/<agent>_<split>)
        figures=true           agent=mass: a picture per episode (maps, findings, truth, metrics)
        video=true             an MP4 per episode in output_dir/videos/ (views; agent=mass: its map)
        agent.checkpoint=FILE  agent=ppo / sb3_ppo: the trained policy
        launcher.workers=N     worker processes (default auto: one per core; 1: in this process)
        launcher.address=ADDR  launcher=ray: a cluster (auto, HOST:6379, ray://HOST:10001; empty: a local Ray)
        seed=N, threads=N      the seed; torch threads per op (in each worker)

      The paper's experiments (results/NAME/, docs/RESULTS.md; cached under outputs/cache/):
        experiment=NAME scale=small|medium|full [overrides of every row]
          leaderboard (Table 1), ablation (Table 2), threshold (Figure 3),
          budget (Figure 4), failures (Appendix G), breakdown (Appendix A, B),
          feature_matching (Appendix H), sample_efficiency, tuning (split=tune:
          where the tuned settings come from); scale: 20, 200 or all episodes per
          split, or scale=N episodes

      See README.md ("Evaluate an agent") and docs/experiments.md.
  job:
    chdir: false
  run:
    dir: outputs/hydra/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: outputs/hydra/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
