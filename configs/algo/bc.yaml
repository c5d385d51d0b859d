# The learned semantic search (issue 17, paper Eq. 2): imitation of the expert distribution
# on maps of train-task rollouts. See docs/search.md.
name: bc
seed: ${seed}
# Maps are built with this segmenter at perception=learned's threshold, so they look like
# the maps the policy meets at run time.
segmenter: checkpoints/segmenter.pt
detection_threshold: 0.7
# Navigation goals per phase and exploration steps per phase, as agent=mass.
goals_per_phase: 5
explore_steps: [240, 250]
# Image size of the rollouts (the benchmark's 224; the segmenter was trained at 224).
width: 224
height: 224
# Samples (one map per navigation goal, about 10 an episode; about 14 simulator steps each).
# The paper uses 8000; 6000 keep the whole command near an hour (docs/search.md).
maps: 6000
# Who picks each goal while collecting (the expert only labels): probabilities per goal.
# "learned" (a DAgger-style round) needs behaviour_checkpoint, a search checkpoint.
behaviour: {frontier: 0.5, random: 0.5}
behaviour_checkpoint: ""
# Collection processes (one simulator and segmenter each; 2 for the 2-core machine).
workers: 2
# The last share of the collected episodes is held out to watch the loss (train tasks).
held_out_share: 0.05
# The network (paper: 5 layers of 64, 3x3): 4 hidden layers + the output layer.
hidden: 64
dilations: [1, 2, 4, 8]
# Adam, batch 8 as the paper. The paper trains 15 epochs: 8000 maps and 15 epochs would take
# about 40 min of collection and 100 min of training on the 2-core machine, past the
# 2-hour limit; 4 epochs of 6000 take about 20 min (docs/search.md).
lr: 3.0e-4
batch_size: 8
epochs: 4
checkpoint_every: 250
# Val episodes MassAgent(perception=learned, search=learned) is scored on at the end (0: none).
val_episodes: 20
# Torch threads for training (collection workers use one each).
threads: 2
