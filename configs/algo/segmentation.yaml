# The segmenter (issue 5): ground-truth images from train scenes, a compact RGB-D U-Net
# trained on random crops (most around a pickupable object). See docs/perception.md.
name: segmentation
seed: ${seed}
train_images: {split: train, images: 10000, width: 224, height: 224, shard_size: 500, views_per_task: 20, object_view_share: 0.5}
val_images: {split: val, images: 500, width: 224, height: 224, shard_size: 500, views_per_task: 20, object_view_share: 0.5}
widths: [24, 48, 64, 128]
head_width: 48
# Residual blocks at 1/16 resolution after the encoder: context for large objects.
context_blocks: 4
# Add a feature of the whole image (its mean at 1/16) to every pixel there: room context.
image_pooling: true
steps: 24000
batch_size: 8
crop: 128
# Share of crops centred on an object, its class drawn uniformly (rare classes as often as
# common ones); the rest are uniform over the image.
object_crop_share: 0.7
# Mirror each training crop left-right with probability 1/2 (inputs and labels).
flip: true
checkpoint_every: 500
lr: 3.0e-3
weight_decay: 1.0e-4
# none | inverse_sqrt_frequency (rare classes weigh more in the cross-entropy)
class_weighting: none
# Weight of a soft Dice loss added to the cross-entropy (0: none); every class present in
# a batch counts the same in it, however few its pixels (docs/perception.md: with 1.0,
# miou_pickupable on 500 fresh val images went from 0.323 to 0.422; 2.0 with flips
# gave 0.498 against 0.476 with 1.0 and no flips).
dice_weight: 2.0
# auto | float32 | bfloat16: the training forward pass under bfloat16 autocast (weights,
# optimizer and loss stay float32), 1.25x the steps a second on a CPU with bfloat16 units
# (AMX or AVX512-BF16); where they are absent bfloat16 is emulated and tens of times slower.
# auto (default) picks bfloat16 only where the CPU has them (mass_rl.cpu, logged).
precision: auto
# Torch threads: 2 uses both cores of the 2-core machine (1.6x the steps a second of one
# thread); set 1 when another process computes beside it (two threads then thrash).
threads: 2
