# The segmenter (issue 5): ground-truth images from train scenes, a compact RGB-D U-Net.
name: segmentation
seed: ${seed}
train_images: {split: train, images: 10000, width: 224, height: 224, shard_size: 500, views_per_task: 20}
val_images: {split: val, images: 500, width: 224, height: 224, shard_size: 500, views_per_task: 20}
widths: [16, 32, 64, 96]
epochs: 4
batch_size: 32
lr: 3.0e-3
weight_decay: 1.0e-4
# none | inverse_sqrt_frequency (rare classes weigh more in the cross-entropy)
class_weighting: none
threads: 2
