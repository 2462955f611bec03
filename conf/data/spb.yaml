# St Petersburg facades (Urban-Research-Lab), train folder only: ROOT/{images,labels}/train.
# Classes (dataset.yaml): 0 window, 1 cantilever, 2 arch, 3 signboard, 4 win_ad, 5 door.
# Its own seeded split of that one folder: files ranked by sha256("<seed>:<stem>"), 70/10/20.
defaults:
  - yolo
  - _self_

root: ${paths.data_dir}/spb_facades
source: spb
window_class: 0
split_mode: hash
subset: train
complete_labels: false  # many windows (upper floors, cut ones) are left unlabelled
