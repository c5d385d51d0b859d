# Ground-truth segmentation (the "GT Segmentation" ablation; privileged).
name: gt
