# windowcount stats data=NAME [data.root=PATH] [data.split=...] [data.ann_file=FILE]
defaults:
  - paths: default
  - data: cmp
  - _self_
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - override hydra/help: stats

task_name: stats
data:
  split: all            # stats describe the whole root unless data.split=train|val|test

hydra:
  output_subdir: null   # prints one JSON line, writes nothing
  run:
    dir: .
