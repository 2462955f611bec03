# @package _global_
# The paper's network "after training" (the second column of Table I, issue 16): fine-tune an
# experiment=paper_source run on data=drone (cmp + spb + LabelMeFacade train photos and synthetic
# UAV flights over procedural and photo facades) with the drone-view augmentation of
# experiment=drone_fpn, as the paper trains on UAV images after zju. Give the source weights:
#   python train.py experiment=paper_combined init_from=outputs/paper_source/<run>/checkpoints/last.ckpt
# Network and decoder stay the paper's (model=paper: ShuffleNetV2 1.0, corners + tags). The
# shipped detector (trained on data=drone's train splits only) stays the distillation teacher:
# its heatmaps cover the windows spb / LabelMeFacade leave unlabelled and those cut by the frame.
# Measured (fp32, 2 CPU cores; from paper_source's stage-2 checkpoint, 33 min incl. generating
# the flights): it lost ground on every val split (rectified val 0.587 at 32 px vs the stage-2
# file's 0.676; drone val at 384 px 0.509 vs 0.565) and on test (cmp 0.475 vs 0.590, one pass):
# the fresh Adam at 5e-4 dipped and 6 epochs did not recover it. paper_source's stage 3 (a restart
# at 5e-4 from a later checkpoint) did not dip, so the next try is more epochs at <= 5e-4 from
# the shipped (stage-3) file; not run yet.
defaults:
  - override /data: drone
  - override /model: paper
task_name: paper_combined
require_init_from: true   # init_from=PATH (a paper_source .ckpt or exported .safetensors) is required
model:
  epochs: 6
  optim:
    lr: 5.0e-4
    milestones: [5]
  loss:
    heatmap: focal
    push: exp
    incomplete_negative_weight: 0.1   # confident negatives far from any label on incomplete items
    incomplete_confidence: 0.3
  codec:
    tag_threshold: 1.0
    center_threshold: 0.1   # the centre check, chosen on val (benchmarks/decoder_sweep.py; the run below validated at 0.3)
    label_region_margin: 0.5
  distill:
    teacher: ${paths.checkpoint_dir}/${paths.default_model}
    weight: 1.0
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
  check_val_every_n_epoch: 6   # one val pass (597 drone val images, ~5 min for this network here) at the end
