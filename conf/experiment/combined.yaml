# @package _global_
# "After training": fine-tune the source model on real + UAV-style views (data=real: cmp + spb +
# synthetic flights over procedural and CMP-train facades), as the paper trains on zju + UAV
# images after zju. Give the source weights:
#   python train.py experiment=combined init_from=outputs/source/<run>/checkpoints/last.ckpt
defaults:
  - override /data: real
  - override /model: efficientnet_lite0
task_name: combined
require_init_from: true   # init_from=PATH is required (an error without it)
model:
  epochs: 6
  optim:
    lr: 3.0e-4
    milestones: [5]
datamodule:
  samples_per_epoch: 320
  num_workers: 1
trainer:
  check_val_every_n_epoch: 3
