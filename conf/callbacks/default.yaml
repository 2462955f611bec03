model_checkpoint:             # the best epoch on val/ap50
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${output_dir}/checkpoints
  filename: "epoch{epoch:03d}-ap50_{val/ap50:.3f}"
  monitor: val/ap50
  mode: max
  save_top_k: 1
  save_last: false            # last.ckpt is last_checkpoint's: Lightning's moves only when val/ap50 improves
  auto_insert_metric_name: false
last_checkpoint:              # last.ckpt after every epoch and on SIGTERM / Ctrl+C: resume with ckpt_path=.../last.ckpt
  _target_: windowcount.pipelines.checkpointing.LastCheckpoint
  dirpath: ${output_dir}/checkpoints
  filename: last
  stop_on_sigint: true        # a first Ctrl+C finishes the batch, saves and stops; a second stops at once
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: epoch
progress_bar:
  _target_: lightning.pytorch.callbacks.TQDMProgressBar
  refresh_rate: 10
