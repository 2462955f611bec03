model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${output_dir}/checkpoints
  filename: "epoch{epoch:03d}-ap50_{val/ap50:.3f}"
  monitor: val/ap50
  mode: max
  save_top_k: 1
  save_last: true             # last.ckpt: resume with ckpt_path=.../last.ckpt
  auto_insert_metric_name: false
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: epoch
progress_bar:
  _target_: lightning.pytorch.callbacks.TQDMProgressBar
  refresh_rate: 10
