# Uniform over reachable cells.
name: random
# Navigation goals per phase (paper: 5).
goals_per_phase: 5
