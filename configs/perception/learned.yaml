# The shipped learned segmenter (train.py algo=segmentation writes one).
name: learned
checkpoint: checkpoints/segmenter.pt
