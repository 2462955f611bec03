# Synthetic UAV facade flights (src/synthetic/generator.py), single frames as detection samples.
# root: null -> flights generated from `seed` into cache_dir on first use (each split its own
# seed stream: no facade shared between train/val/test); root: DIR -> flights written by
# `windowcount synthesize out=DIR`, split 70/10/20 by folder name.
_target_: windowcount.datasets.synthetic_frames.SyntheticFrames
_convert_: all
root: null
split: train            # train | val | test | all
num_sequences: {train: 40, val: 5, test: 5}
seed: 0
cache_dir: ${paths.cache_dir}/synthetic
frame_stride: 2         # neighbouring frames overlap by ~70%
min_in_frame: 0.5       # ignore (don't care) windows mostly outside the frame ...
max_occluded: 0.6       # ... or mostly hidden by trees / poles
on_bad_image: warn
generator:              # overrides of conf/synthetic.yaml's generator keys
  source: procedural    # procedural | cmp
  cmp: {root: "${paths.data_dir}/cmp_facade"}
  flight: {}
  render: {}
  procedural: {}
