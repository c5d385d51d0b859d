# Ground-truth places of the changed objects ("GT Semantic Search"; privileged).
name: oracle
# Navigation goals per phase (paper: 5).
goals_per_phase: 5
