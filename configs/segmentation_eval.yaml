# Segmentation evaluation config (python -m mass_rl.evaluation.segmentation), e.g.
#   python -m mass_rl.evaluation.segmentation checkpoint=checkpoints/segmenter.pt images=500

# The checkpoint to evaluate (train.py algo=segmentation writes them).
checkpoint: checkpoints/segmenter.pt
# The split the images come from: train | val | test.
split: val
# How many ground-truth images to render (kept in out/images and reused by a rerun).
images: 500
# Their resolution in pixels.
width: 224
height: 224
# The image sampler's seed (training uses others) and its share of views centred on an object.
seed: 1000
object_view_share: 0.5
# Rows of the picture: the views with the most non-structure pixels.
show: 4
# The picture's last column keeps the pixels predicted with at least this confidence.
threshold: 0.9
# metrics.jsonl, segmentation.png and the image set go here.
out: outputs/segmentation_eval

hydra:
  help:
    app_name: mass_rl.evaluation.segmentation
    template: |-
      python -m mass_rl.evaluation.segmentation: evaluate a segmentation checkpoint on
      ground-truth images of a split (mIoU, per-class IoU, confidence-threshold sweep) and
      draw RGB, ground truth and prediction for a few of them.

      Usage: python -m mass_rl.evaluation.segmentation [key=value ...]

      Options:
        checkpoint=FILE        the checkpoint (default checkpoints/segmenter.pt)
        split=val              train | val | test (default val)
        images=500             ground-truth images to render and score (reused by a rerun)
        width=224, height=224  their resolution in pixels
        seed=1000              the image sampler's seed
        object_view_share=0.5  share of views centred on an object, in [0, 1]
        show=4                 rows of the picture (0: none)
        threshold=0.9          the picture's confidence threshold, in [0, 1]
        out=DIR                metrics.jsonl, segmentation.png, images/ (default outputs/segmentation_eval)

      Prints one JSON line per figure. See README.md ("Train the segmenter").
  job:
    chdir: false
  run:
    dir: outputs/hydra/${now:%Y-%m-%d}/${now:%H-%M-%S}
