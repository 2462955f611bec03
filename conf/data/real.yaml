# What we have for real: cmp + spb (parts reuse conf/data/cmp.yaml and spb.yaml, so their
# splits are the same as when used alone). Part roots are relative to `root`.
# To add the synthetic UAV views once they land: add `- synthetic@parts.synthetic` to the
# defaults, `parts.synthetic.root: <folder under root>` (or an absolute path) and a weight.
defaults:
  - cmp@parts.cmp
  - spb@parts.spb
  - _self_

_target_: src.datasets.combined.CombinedDataset
_recursive_: false      # CombinedDataset builds its parts (passing split and root) itself
root: ${paths.data_dir}
split: train            # given to every part
source: real
parts:
  cmp:
    root: cmp_facade
  spb:
    root: spb_facades
weights:                # share of draws per source for a weighted sampler (null: by size)
  cmp: 0.5
  spb: 0.5
