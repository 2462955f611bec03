# @package _global_
# Seconds-long end-to-end check of a config: python train.py experiment=smoke [data=...]
# (default data: synthetic_tiny, a few small generated flights: needs no dataset)
defaults:
  - override /data: synthetic_tiny
task_name: smoke
trainer:
  max_epochs: 1
  limit_train_batches: 2
  limit_val_batches: 2
  num_sanity_val_steps: 0
datamodule:
  batch_size: 2
  eval_batch_size: 2
  num_workers: 0
