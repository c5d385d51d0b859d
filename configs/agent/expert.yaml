# Privileged greedy expert (envs.expert.GreedyExpert): reads ground-truth
# simulator state; an upper reference, not a method.
name: expert
