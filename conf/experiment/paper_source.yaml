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
# Measured (fp32, 2 CPU cores, 1.4-1.7 img/s): val AP50 0.000 through epoch 14, 0.031 at epoch 16,
# 0.123 when stopped by time (68 min, epoch 18): rising, not yet useful; it needs its 40 epochs.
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
  distill:
    teacher: ${paths.checkpoint_dir}/${paths.default_model}
    weight: 1.0
datamodule:
  samples_per_epoch: 320
  num_workers: 1
trainer:
  check_val_every_n_epoch: 4
