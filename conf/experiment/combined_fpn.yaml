# @package _global_
# "After training" for model=lite0_fpn: fine-tune the source_fpn model on rectified photos + UAV
# views (data=real), as the paper trains on zju + UAV images after zju:
#   python train.py experiment=combined_fpn init_from=outputs/source_fpn/<run>/checkpoints/last.ckpt
defaults:
  - override /data: real
  - override /model: lite0_fpn
task_name: combined_fpn
require_init_from: true
model:
  epochs: 26
  optim:
    lr: 1.0e-3
    milestones: [20, 24]
datamodule:
  samples_per_epoch: 320
  num_workers: 1
trainer:
  check_val_every_n_epoch: 4
