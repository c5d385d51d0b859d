# MaSS (mass_rl.agent.MassAgent): maps both phases, compares them, puts things back.
# Its segmenter and search policy come from the perception and search groups.
name: mass
seed: ${seed}
perception: ${perception}
search: ${search}
# Steps each phase may spend exploring (walkthrough, unshuffle); the rest of the
# unshuffle's 500 goes to rearranging.
explore_steps: [240, 250]
# Pickups tried per object, each from another viewpoint.
max_attempts: 2
