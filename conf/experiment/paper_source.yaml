# @package _global_
# The paper's network (model=paper: Li et al.'s ShuffleNetV2 1.0 + two 3-deconvolution
# 256-channel heads, corner + centre heatmaps, identity tags, the tag-grouping decoder) trained
# from scratch, without ImageNet weights, on rectified facade photos (data=rectified: the cmp +
# spb train splits): the "pre-trained" column of Table I (issue 16).
#   python train.py experiment=paper_source [paths.default_model=...] [model.epochs=N]
# What replaces the missing ImageNet start: the heatmaps of the shipped detector
# (model.distill.teacher; it was trained on the train splits only) as dense soft targets beside
# the labels. Losses as model=shufflenet_small (focal heatmaps, Newell's exp push: tags of one
# window within ~1, hence codec.tag_threshold 1). Network and decoder are the paper's.
# Measured (fp32, 2 CPU cores, 1.4-1.7 img/s, bf16 is emulated on this CPU), three resumed stages
# (sessions), 236 min in all; each stage init_from the last.ckpt of the one before (a fresh Adam):
#   1. 18 epochs at lr 1e-3 (x0.1 at 17; 68 min): val AP50 0.000 through epoch 14, 0.123 at the stop.
#   2. seed=7 model.epochs=18 'model.optim.milestones=[13,16]' (80 min): 0.045 / 0.218 / 0.304 /
#      0.270 / 0.394 / 0.354 / 0.456 / 0.446 / 0.464 after epochs 2-18.
#   3. seed=11 model.epochs=22 model.optim.lr=5e-4 'model.optim.milestones=[18]' (88 min; no dip
#      after the restart at the lower rate): 0.523 / 0.554 / 0.586 / 0.575 / 0.547 / 0.599 / 0.609 /
#      0.590 / 0.656 / 0.650 / 0.634 after epochs 2-22 (centre check 0.5, 384 px, as train.py logs it).
# The shipped checkpoints/paper_shufflenet is stage 3's last.ckpt. Decoding chosen on this val split
# afterwards (benchmarks/decoder_sweep.py): centre check 0.1; corner peaks from 0.2 and a grouping
# distance cost of 0.1 per cell, the peaks in (0.15, 0.2] only filling missing corners (was 0.1 / 0.01:
# weak peaks joined the wrong windows); one pass with windows ~30 px (evaluate.py
# predict.window_px=30) val AP50 0.790 (0.701 before); with test-time flip and scales
# (predict.flip_tta=true 'predict.tta_scales=[0.8,1,1.2]') 0.840 (0.853 with the old decoding).
# The single 40-epoch schedule below (x0.1 at 32 and 38, ~2.7 h here) was not run as one.
defaults:
  - override /data: rectified
  - override /model: paper
task_name: paper_source
model:
  epochs: 40
  optim:
    lr: 1.0e-3
    milestones: [32, 38]
  loss:
    heatmap: focal
    push: exp
  codec:
    tag_threshold: 1.0
    center_threshold: 0.1   # the centre check, chosen on val after the run (0 / 0.1 / 0.2 / 0.3 / 0.5)
    peak_threshold: 0.2     # corner peaks grouped from here (0.1 / 0.15 / 0.2 / 0.25 / 0.3 / 0.4), chosen on val after the run
    distance_weight: 0.1    # grouping cost per map cell from a group's corners (0 / 0.01 / 0.03 / 0.1 / 0.3), the same
    weak_peak_threshold: 0.15   # peaks in (0.15, 0.2] fill missing corners only (null / 0.05 / 0.1 / 0.15), the same
  distill:
    teacher: ${paths.checkpoint_dir}/${paths.default_model}
    weight: 1.0
datamodule:
  samples_per_epoch: 320
  num_workers: 1
trainer:
  check_val_every_n_epoch: 4
