# Root config of train.py:  python train.py [data=cmp] [model=lite0_fpn] [trainer=default] ...
# The default model is the shipped detector's network (ImageNet EfficientNet-Lite0 + FPN): on the
# default data it reached val AP50 0.78 in 15 minutes on 2 CPU cores; model=shufflenet_small (from
# scratch) made no progress in 15 minutes (issue 16).
# Groups: data/ (datasets), model/ (network + codec + loss + schedule), trainer/, callbacks/,
# logger/, experiment/ (whole recipes), hparams_search/ (Optuna sweeps).
defaults:
  - _self_
  - paths: default
  - hydra: default
  - data: cmp
  - model: lite0_fpn
  - trainer: default
  - callbacks: default
  - logger: tensorboard
  - experiment: null
  - hparams_search: null
  - override hydra/help: train

task_name: train
seed: 42
# Resume a run (weights, optimizer, scheduler, epoch/step counters, best-checkpoint tracking): a
# Lightning .ckpt, e.g. outputs/train/<date>_<time>/checkpoints/last.ckpt, written after every
# epoch and when SIGTERM / Ctrl+C stops the run. The data order is not restored: docs/detector.md.
ckpt_path: null
# Fine-tune: initialise the network's weights from a checkpoint (.ckpt or shipped .safetensors)
# with a fresh optimizer and schedule (the paper's "pre-trained" -> "after training").
init_from: null
init_strict: true   # false: load only the tensors whose names and shapes match (a new neck/head over a trained backbone)
# Run folder (Hydra's); checkpoints and TensorBoard logs go below it.
output_dir: ${hydra:runtime.output_dir}
# Metric returned to sweepers (Optuna maximises it).
optimized_metric: val/ap50

datamodule:
  batch_size: 8
  eval_batch_size: 4
  num_workers: 2
  train_split: train
  val_split: val
  test_split: test
  weighted_sampling: true     # use the dataset's sample_weights() when it has them
  samples_per_epoch: null     # null: the train split's size
  val_long_side: null         # null: model.codec.input_long_side
  augment:                    # src/datasets/augment.py AugmentConfig
    output_size: ${model.codec.input_long_side}
    window_width: [12, 100]   # crops rescaled so the median window is this wide (px); CMP at 384: 11-28 px
    max_upscale: 4.0
    rotate: 15                # degrees, +-
    scale: [0.85, 1.15]
    shift: 0.1                # fraction of the crop, +-
    affine_p: 0.7
    perspective: [0.02, 0.08] # drone pitch / yaw
    perspective_p: 0.4
    hflip_p: 0.5              # with the left/right corner swap
    color_p: 0.8
    brightness: 0.3
    contrast: 0.3
    saturation: 0.3
    hue: 0.05
    blur_p: 0.2
    # Drone views and degradations (issue 14), all off here; experiment=drone_fpn turns them on.
    drone_p: 0.0              # replace rescale+crop by a pinhole camera over the facade plane
    drone_distance_m: [5, 12]
    drone_pitch_deg: [-30, 30]   # > 0 looks up
    drone_yaw_deg: [-35, 35]
    drone_roll_deg: [-3, 3]
    drone_focal: [0.8, 1.1]   # x output size (the Tello: 920 px at 960)
    drone_window_m: [1.0, 1.5]   # metric width given to the median window
    cut_labels: full          # full: a cut window keeps its whole quad; visible: its visible part, as annotators label
    min_visible_fraction: 0.25   # (visible) drop windows less visible than this
    motion_blur_p: 0.0
    defocus_p: 0.0
    overcast_p: 0.0           # flat grey grading
    low_contrast_p: 0.0
    noise_p: 0.0
    compress_p: 0.0           # downscale + JPEG blocking, like a video stream
    exposure_p: 0.0
