# @package _global_
# "Pre-trained" for model=lite0_fpn: rectified facade photos (data=rectified: CMP + SPB), the
# backbone initialised from the source model of experiment=source (its neck and heads are new):
#   python train.py experiment=source_fpn init_from=PATH/TO/source.safetensors
# The CPU run of checkpoints/README.md: 20 epochs x 320 crops, ~30 min on 2 cores (fp32).
defaults:
  - override /data: rectified
  - override /model: lite0_fpn
task_name: source_fpn
require_init_from: true
init_strict: false
model:
  epochs: 20
  optim:
    lr: 1.0e-3
    milestones: [16, 19]
datamodule:
  samples_per_epoch: 320
  num_workers: 1
trainer:
  check_val_every_n_epoch: 4
