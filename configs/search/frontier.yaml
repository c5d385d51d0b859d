# The nearest boundary between seen and unseen floor.
name: frontier
# Navigation goals per phase (paper: 5).
goals_per_phase: 5
