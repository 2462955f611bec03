# @package _global_
# Li et al.'s network and schedule on the CMP facades:  python train.py experiment=paper_cmp
defaults:
  - override /data: cmp
  - override /model: paper
  - override /trainer: default
task_name: paper_cmp
