# "drone": every real source we have plus synthetic UAV climbs over procedural facades and over
# real photos (cmp, spb, labelmefacade) used as flat facade textures. Parts reuse
# conf/data/{cmp,spb,labelmefacade,synthetic}.yaml; part roots are relative to `root`.
# split=val is "drone val", the named validation set on which the detector's operating threshold
# is chosen: the cmp, spb and labelmefacade val parts plus the val flights of the four uav parts.
# The uav parts over photos take their textures with `split: match`: train flights over the
# train photos of that dataset, val flights over its val photos, test over test, so no val/test
# photo is trained on (unlike data=real's uav_cmp, which draws every split from cmp train).
# The uav flights are generated into paths.cache_dir on first use (each part its own seed).
defaults:
  - cmp@parts.cmp
  - spb@parts.spb
  - labelmefacade@parts.labelmefacade
  - synthetic@parts.uav_procedural
  - synthetic@parts.uav_cmp
  - synthetic@parts.uav_spb
  - synthetic@parts.uav_labelmefacade
  - _self_

_target_: windowcount.datasets.combined.CombinedDataset
_recursive_: false      # CombinedDataset builds its parts (passing split and root) itself
root: ${paths.data_dir}
split: train            # given to every part
source: drone
parts:
  cmp:
    root: cmp_facade
    complete_labels: true     # every window labelled
  spb:
    root: spb_facades
    complete_labels: false    # upper floors / cut windows left unlabelled
  labelmefacade:
    root: labelmefacade
    complete_labels: false    # many windows left unlabelled
  # the uav parts' complete_labels is taken from their flights: true over procedural and cmp
  # facades, false over spb and labelmefacade photos (set complete_labels: to force one)
  uav_procedural:
    root: null
    seed: 0
    num_sequences: {train: 20, val: 3, test: 3}
    generator: {source: procedural}
  uav_cmp:
    root: null
    seed: 1
    num_sequences: {train: 20, val: 3, test: 3}
    generator: {source: cmp, cmp: {root: "${paths.data_dir}/cmp_facade", split: match}}
  uav_spb:
    root: null
    seed: 2
    num_sequences: {train: 20, val: 3, test: 3}
    generator: {source: spb, spb: {root: "${paths.data_dir}/spb_facades", split: match}}
  uav_labelmefacade:
    root: null
    seed: 3
    num_sequences: {train: 20, val: 3, test: 3}
    generator: {source: labelmefacade, labelmefacade: {root: "${paths.data_dir}/labelmefacade", split: match}}
weights:                # share of draws per source for a weighted sampler (null: by size)
  cmp: 0.2
  spb: 0.15
  labelmefacade: 0.2
  uav_procedural: 0.1
  uav_cmp: 0.15
  uav_spb: 0.1
  uav_labelmefacade: 0.1
