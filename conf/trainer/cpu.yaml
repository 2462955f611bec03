# CPU training: bf16 autocast (channels_last is set by the model config).
defaults:
  - default
accelerator: cpu
precision: bf16-mixed
