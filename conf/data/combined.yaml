# zju + iiith as the paper trained (3,143 zju + 77 IIIT-H training images). Part configs are
# conf/data/zju.yaml and iiith.yaml; their roots are relative to `root`.
defaults:
  - zju@parts.zju
  - iiith@parts.iiith
  - _self_

_target_: windowcount.datasets.combined.CombinedDataset
_recursive_: false      # CombinedDataset builds its parts (passing split and root) itself
root: ${paths.data_dir}
split: train            # given to every part
source: combined
parts:
  zju:
    root: zju
    val_fraction: 0     # train on all of TRAIN (3,143) as the paper did; val comes from iiith's val split
  iiith:
    root: iiith
# Share of draws per source for a weighted sampler, so the small UAV set is not drowned
# (our choice; the paper does not give one). null: in proportion to part size.
weights:
  zju: 0.75
  iiith: 0.25
