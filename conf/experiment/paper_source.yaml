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
# One schedule, ~2 h on this CPU (issue 16; the measured run, seed 42):
#   python train.py experiment=paper_source
# trains on 256 x 256 crops (windows at the same 12-100 px as at 384: each crop holds less
# facade, not smaller windows; 3.5 img/s fp32 with the teacher against 1.3 at 384) and validates
# at 384. 68 epochs of 320 crops, Adam 1e-3 halved at 18, 36, 50 and 60: 111 min wall on 2 cores
# (AMD EPYC, fp32, a val pass every 8 epochs ~1 min). Val AP50 as train.py logs it (the decoding
# below, 384 px): 0.000 / 0.226 / 0.478 / 0.492 / 0.619 / 0.629 / 0.646 / 0.660 after epochs
# 8-64. benchmarks/decoder_sweep.py on its last.ckpt (rectified val, 94 images): one pass with
# windows ~24 px 0.710 (20 / 30 / 40 px: 0.707 / 0.672 / 0.561), flip + 3 sizes at 30 px 0.828.
# The shipped checkpoints/paper_shufflenet came from the same recipe at 384 px crops, run in three
# resumed stages (236 min; each stage init_from the last.ckpt of the one before, a fresh Adam),
# and stays a little ahead on val (one pass 0.790 at 30 px, flip + 3 sizes 0.840):
#   1. datamodule.augment.output_size=384 model.epochs=18 model.optim.gamma=0.1 'model.optim.milestones=[17]'
#      trainer.check_val_every_n_epoch=4 (68 min): val 0.000 through epoch 14, 0.123 at the stop.
#   2. the same with seed=7 'model.optim.milestones=[13,16]' (80 min): 0.464 after epoch 18.
#   3. the same with seed=11 model.epochs=22 model.optim.lr=5e-4 'model.optim.milestones=[18]'
#      (88 min): 0.523 after epoch 2 up to 0.656 / 0.650 / 0.634 after epochs 18 / 20 / 22
#      (centre check 0.5, corner peaks from 0.1, as train.py then decoded).
# Decoding chosen on val after stage 3 (benchmarks/decoder_sweep.py): centre check 0.1; corner
# peaks from 0.2 and a grouping distance cost of 0.1 per cell, the peaks in (0.15, 0.2] only
# filling missing corners (was 0.1 / 0.01: weak peaks joined the wrong windows); the one-schedule
# run validates and exports with the same keys.
defaults:
  - override /data: rectified
  - override /model: paper
task_name: paper_source
model:
  epochs: 68
  optim:
    lr: 1.0e-3
    milestones: [18, 36, 50, 60]
    gamma: 0.5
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
  augment:
    output_size: 256      # training crops; val and export stay at codec.input_long_side (384)
trainer:
  check_val_every_n_epoch: 8
  precision: auto         # bf16-mixed on a CPU with avx512_bf16 / AMX (2.6x for this network), else 32-true (the measured run); overrides trainer=cpu: force with trainer.precision=bf16-mixed
