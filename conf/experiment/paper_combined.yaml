# @package _global_
# The paper's network "after training" (the second column of Table I, issue 16): fine-tune an
# experiment=paper_source run on data=drone (cmp + spb + LabelMeFacade train photos and synthetic
# UAV flights over procedural and photo facades) with the drone-view augmentation of
# experiment=drone_fpn, as the paper trains on UAV images after zju. Give the source weights:
#   python train.py experiment=paper_combined init_from=outputs/paper_source/<run>/checkpoints/last.ckpt
# Network and decoder stay the paper's (model=paper: ShuffleNetV2 1.0, corners + tags). The
# shipped detector (trained on data=drone's train splits only) stays the distillation teacher:
# its heatmaps cover the windows spb / LabelMeFacade leave unlabelled and those cut by the frame.
# Recipe (issue 16, third try): a low rate with the backbone at a quarter of it, and a mix that
# keeps half the draws on the rectified photos, as the source run saw them (cmp + spb 0.55, half
# the crops drone-warped, windows 12-100 px), so the fine-tune does not forget them.
# Measured (fp32, 2 CPU cores; from the shipped stage-3 file, checkpoints/paper_shufflenet; 8
# epochs; 62 min wall here, 4 of the epochs sharing the 2 cores with a second run: alone an epoch
# takes 3.7 min and a val pass 4, so about 40 min, + 8 min generating the flights once):
#   train.py's drone val 0.593 / 0.582 after epochs 4 / 8. benchmarks/decoder_sweep.py on its
#   last.ckpt: drone val (597 images, 384 px) 0.611 vs the source file's 0.609 (cmp 0.595 / spb
#   0.745 / LabelMeFacade 0.214 / synthetic 0.791 vs 0.584 / 0.751 / 0.188 / 0.814); rectified val
#   one pass (24 px) 0.677 vs 0.701, with flip + 3 sizes 0.850 vs 0.853. So it holds its ground on
#   drone views but does not gain; the shipped file stays the source one. With the decoding chosen
#   later (corner peaks from 0.2, distance cost 0.1, before the weak-peak fill; the run validated at 0.1 / 0.01): drone
#   val 0.671 vs 0.673, rectified val one pass (30 px) 0.754 vs 0.783; with the weak-peak fill too
#   (the shipped decoding) 0.677 vs 0.678 and 0.761 vs 0.790: still no gain.
#   The same with model.distill.weight=3 (the teacher is the stronger drone-view model): drone val
#   0.608, rectified val one pass 0.679 (train.py's drone val 0.597 / 0.581): no gain either.
# Earlier tries lost ground: from stage 2 at lr 5e-4, 6 epochs (the Adam restart dipped; drone val
# 0.509 vs 0.565); from stage 3 at 2e-4, 8 epochs, the data=drone mix (drone val 0.580, rectified
# val 0.651); from stage 3 at 1e-4 with backbone_lr_scale 0.25 but the data=drone mix (train.py's
# drone val 0.572 after epoch 4, stopped there).
defaults:
  - override /data: drone
  - override /model: paper
task_name: paper_combined
seed: 22                  # the measured run's
require_init_from: true   # init_from=PATH (a paper_source .ckpt or exported .safetensors) is required
data:
  weights:              # half the draws on the rectified photos (data=drone: cmp 0.2, spb 0.15, ...)
    cmp: 0.3
    spb: 0.25
    labelmefacade: 0.15
    uav_procedural: 0.05
    uav_cmp: 0.1
    uav_spb: 0.1
    uav_labelmefacade: 0.05
model:
  epochs: 8
  optim:
    lr: 1.0e-4
    backbone_lr_scale: 0.25
    milestones: [7]
  loss:
    heatmap: focal
    push: exp
    incomplete_negative_weight: 0.1   # confident negatives far from any label on incomplete items
    incomplete_confidence: 0.3
  codec:
    tag_threshold: 1.0
    center_threshold: 0.1   # the centre check, chosen on val (benchmarks/decoder_sweep.py; the run below validated at 0.3)
    peak_threshold: 0.2     # as the source file decodes (chosen on val: experiment=paper_source)
    distance_weight: 0.1
    weak_peak_threshold: 0.15
    label_region_margin: 0.5
  distill:
    teacher: ${paths.checkpoint_dir}/${paths.default_model}
    weight: 1.0
datamodule:
  samples_per_epoch: 320
  num_workers: 1
  augment:
    window_width: [12, 100]       # as the source run (the default of train.yaml)
    cut_labels: visible           # a window cut by the crop is labelled by its visible part
    min_visible_fraction: 0.25
    drone_p: 0.5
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
  precision: auto              # bf16-mixed on a CPU with avx512_bf16 / AMX, else 32-true (the measured run); force with trainer.precision=...
  check_val_every_n_epoch: 4   # a val pass (597 drone val images, ~4 min for this network here) at epochs 4 and 8
