# What we have: cmp + spb (rectified photos) + synthetic UAV flights, procedural facades and
# real CMP facades (train-split facades only, so no CMP test facade is seen in training).
# Parts reuse conf/data/{cmp,spb,synthetic}.yaml; part roots are relative to `root`.
defaults:
  - cmp@parts.cmp
  - spb@parts.spb
  - synthetic@parts.uav_procedural
  - synthetic@parts.uav_cmp
  - _self_

_target_: windowcount.datasets.combined.CombinedDataset
_recursive_: false      # CombinedDataset builds its parts (passing split and root) itself
root: ${paths.data_dir}
split: train            # given to every part
source: real
parts:
  cmp:
    root: cmp_facade
  spb:
    root: spb_facades
  uav_procedural:
    root: null          # generated into paths.cache_dir on first use
    num_sequences: {train: 20, val: 3, test: 3}
    generator: {source: procedural}
  uav_cmp:
    root: null
    seed: 1
    num_sequences: {train: 20, val: 3, test: 3}
    generator: {source: cmp, cmp: {root: "${paths.data_dir}/cmp_facade", split: train}}
weights:                # share of draws per source for a weighted sampler (null: by size)
  cmp: 0.3
  spb: 0.2
  uav_procedural: 0.25
  uav_cmp: 0.25
