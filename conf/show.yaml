# windowcount show data=NAME n=8 out=FILE.png
defaults:
  - paths: default
  - data: cmp
  - _self_
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - override hydra/help: show

task_name: show
n: 8              # images on the sheet (spread evenly over the dataset)
out: dataset_sheet.png
cols: 4
cell: 400         # px, each image is scaled to fit cell x cell
shuffle: false    # true: a seeded random choice instead of evenly spread
seed: 0

hydra:
  output_subdir: null   # a look-only tool: no run folder, no .hydra/
  run:
    dir: .
