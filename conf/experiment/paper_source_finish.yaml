# @package _global_
# The finishing stage of experiment=paper_source (issue 16): a paper_source run's weights trained
# 8 more epochs on full 384 x 384 crops (the ~2 h schedule trains on 256 px crops), a fresh Adam
# at 2.5e-4 halved at epochs 4 and 6, a val pass at 4 and 8. Everything else is paper_source's
# (network, losses, distillation teacher, decoding, data=rectified).
#   python train.py experiment=paper_source_finish init_from=outputs/paper_source/<run>/checkpoints/last.ckpt
# The measured run (seed 42, from the measured paper_source run's last.ckpt; AMD EPYC, 2 cores,
# fp32): 31.5 min wall, 3:46-4:01 per epoch of 320 crops. Val AP50 as train.py logs it (384 px,
# this decoding) 0.652 after epoch 4 and 0.687 after 8 (paper_source ended at 0.660).
# benchmarks/decoder_sweep.py on its last.ckpt, rectified val (94 images): one pass with windows
# ~30 px 0.768 (24 px: 0.744; paper_source alone: 0.672 / 0.710), flip + 3 sizes at 30 px 0.828
# (the same as paper_source alone). Both stages: ~143 min; the shipped paper_shufflenet (236 min,
# three stages at 384) stays ahead on val: 0.790 / 0.840.
defaults:
  - paper_source
  - _self_
task_name: paper_source_finish
require_init_from: true   # init_from=PATH (a paper_source .ckpt or exported .safetensors) is required
model:
  epochs: 8
  optim:
    lr: 2.5e-4
    milestones: [4, 6]
    gamma: 0.5
datamodule:
  augment:
    output_size: 384      # the codec's input size: full crops, as val and the exported file
trainer:
  check_val_every_n_epoch: 4
