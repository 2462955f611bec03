# Rectified facade photos only: cmp + spb (the "source" domain, as zju is in the paper). Parts
# reuse conf/data/cmp.yaml and spb.yaml, so their splits are the same as when used alone.
defaults:
  - cmp@parts.cmp
  - spb@parts.spb
  - _self_

_target_: windowcount.datasets.combined.CombinedDataset
_recursive_: false      # CombinedDataset builds its parts (passing split and root) itself
root: ${paths.data_dir}
split: train            # given to every part
source: rectified
parts:
  cmp:
    root: cmp_facade
  spb:
    root: spb_facades
weights:                # share of draws per source for a weighted sampler (null: by size)
  cmp: 0.5
  spb: 0.5
