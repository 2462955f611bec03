# CMP Facade Database, base set: ROOT/base/cmp_bNNNN.{jpg,xml}. Windows = labelname "window".
# Split (no official one): files ranked by sha256("<seed>:<stem>"), cut 70/10/20 (train/val/test).
_target_: windowcount.datasets.cmp.CmpFacade
root: ${paths.data_dir}/cmp_facade
split: train            # train | val | test | all
subset: base
labels: [window]
transposed: true        # the format's <x> are rows, <y> columns (see docs/datasets.md)
fractions: {train: 0.7, val: 0.1, test: 0.2}
seed: 0
image_exts: [.jpg]     # the .png beside each image is the label mask, not a photo
on_bad_image: warn      # unreadable image: warn + skip + count (error: raise)
clip_tolerance: 0.02    # corners <= 2% of W/H outside the image are clipped, farther = error
complete_labels: true   # every window is labelled
