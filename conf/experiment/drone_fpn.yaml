# @package _global_
# Drone-view detector (issue 14): fine-tune the previous shipped model (experiment=combined_fpn,
# kept as checkpoints/pretrained/combined_fpn.safetensors) on data=drone (cmp + spb +
# LabelMeFacade + synthetic UAV flights over procedural, cmp, spb and LabelMeFacade facades)
# with drone-view augmentation (a pinhole camera 5-12 m from the facade, pitch -25..+15 deg, yaw
# -35..+35 deg; cut windows labelled by their visible part; blur, overcast grading, noise,
# compression) and the incomplete-label loss on spb / LabelMeFacade items:
#   python train.py experiment=drone_fpn
# The CPU run and its ablations: checkpoints/README.md, benchmarks/drone_ablation.yaml.
defaults:
  - override /data: drone
  - override /model: lite0_fpn
task_name: drone_fpn
init_from: ${paths.checkpoint_dir}/pretrained/combined_fpn.safetensors
model:
  epochs: 5
  optim:
    lr: 5.0e-4
    milestones: [4]
  loss:
    incomplete_negative_weight: 0.1   # confident negatives far from any label on incomplete items
    incomplete_confidence: 0.3
  codec:
    label_region_margin: 0.5
datamodule:
  samples_per_epoch: 320
  num_workers: 1
  augment:
    window_width: [20, 100]
    cut_labels: visible           # a window cut by the crop is labelled by its visible part
    min_visible_fraction: 0.25
    drone_p: 0.8
    drone_pitch_deg: [-25, 15]
    drone_roll_deg: [-4, 4]
    drone_min_cover: 0.7
    affine_p: 0.3
    rotate: 5
    scale: [0.9, 1.1]
    shift: 0.05
    perspective_p: 0.0
    blur_p: 0.0
    color_p: 0.6
    brightness: 0.2
    contrast: 0.2
    hue: 0.03
    motion_blur_p: 0.25
    defocus_p: 0.15
    overcast_p: 0.4
    low_contrast_p: 0.3
    noise_p: 0.4
    compress_p: 0.5
    exposure_p: 0.3
trainer:
  check_val_every_n_epoch: 5   # one val pass (597 images) at the end
