# Episode viewer config (python -m envs.show). Override on the command line, e.g.
#   python -m envs.show split=val scene=bedroom/2 episode=3 out=DIR video=true

# Which benchmark split the scene is from: train | val | test.
split: val
# The split's scene: an index into scene_seeds(split) (0..19 for val and test, 0..79 for
# train), or a record's room_type/index, e.g. bedroom/2 (the "scene" of episodes.jsonl).
scene: 0
# RoomR's episode index of the scene, 0..49.
episode: 0
# Output folder; null: show/<split>-<scene index>-<episode>.
out: null
# Render resolution in pixels, 16..1024 each.
width: 224
height: 224
# Also write episode.mp4: the privileged expert playing the episode, its RGB, depth and
# ground-truth segmentation beside the plan, dimmed where nothing has been seen yet.
video: false

hydra:
  help:
    app_name: envs.show
    template: |-
      python -m envs.show: render one benchmark episode: both phases' first views and a
      top-down plan as PNGs, and optionally a video of the expert playing it.

      Usage: python -m envs.show [key=value ...]

      Options:
        split=val              train | val | test (default val)
        scene=0                the split's scene: an index (0..19 val/test, 0..79 train)
                               or a record's room_type/index, e.g. scene=bedroom/2
        episode=0              RoomR's episode index, 0..49
        out=DIR                output folder (default show/<split>-<scene>-<episode>)
        width=224, height=224  render resolution in pixels, 16..1024
        video=true             also episode.mp4: the expert's views and the plan as it is seen

      Writes walkthrough_start.png, unshuffle_start.png and plan.png. See README.md
      ("Render an episode").
  job:
    chdir: false
  run:
    dir: outputs/hydra/${now:%Y-%m-%d}/${now:%H-%M-%S}
