# Walkthrough-map viewer config (python -m mass_rl.evaluation.show_map): the options of
# python -m envs.show (configs/show.yaml), e.g.
#   python -m mass_rl.evaluation.show_map split=val scene=kitchen/0 episode=0 out=DIR video=true
defaults:
  - show
  - _self_

hydra:
  help:
    app_name: mass_rl.evaluation.show_map
    template: |-
      python -m mass_rl.evaluation.show_map: run an oracle coverage walkthrough of one
      benchmark episode with the semantic voxel map (ground-truth segmentation) and draw the
      map beside the room's plan, optionally as a video of the map as it grows.

      Usage: python -m mass_rl.evaluation.show_map [key=value ...]

      Options:
        split=val              train | val | test (default val)
        scene=0                the split's scene: an index (0..19 val/test, 0..79 train)
                               or a record's room_type/index, e.g. scene=bedroom/2
        episode=0              RoomR's episode index, 0..49
        out=DIR                output folder (default show/<split>-<scene>-<episode>)
        width=224, height=224  render resolution in pixels, 16..1024
        video=true             also walkthrough_map.mp4: RGB and depth beside the map, a frame a step

      Writes walkthrough_map.png. See README.md ("The semantic voxel map as a torchrl Transform").
