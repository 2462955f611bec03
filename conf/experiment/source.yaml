# @package _global_
# The "source" (pre-trained) model on rectified facade photos, CMP + SPB (data=rectified), as
# the paper first trains on zju: ImageNet EfficientNet-Lite0 backbone + the shufflenet_small head.
# The CPU run of checkpoints/README.md: python train.py experiment=source (fp32, ~45 min on 2 cores).
defaults:
  - override /data: rectified
  - override /model: efficientnet_lite0
task_name: source
model:
  epochs: 30
  optim:
    milestones: [22, 27]
datamodule:
  samples_per_epoch: 320
  num_workers: 1
trainer:
  check_val_every_n_epoch: 3
