# Ground-truth places of the changed objects, both before and after the shuffle, in
# both phases, and the changed openables ("GT Semantic Search"; privileged).
name: oracle
# Navigation goals per phase (paper: 5).
goals_per_phase: 5
