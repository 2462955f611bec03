# @package _global_
# The "source" (pre-trained) model on rectified facades: CMP + SPB (data=rectified), shipped network.
defaults:
  - override /data: rectified
  - override /model: shipped
task_name: source
datamodule:
  samples_per_epoch: 400
