# zju_facade_jcst2020: ROOT/TRAIN/JSON/{images,annotation} (LabelMe, corners left-top,
# left-bottom, right-bottom, right-top), ROOT/TRAIN/XML/{images,annotation} (CMP XML),
# ROOT/TEST/{images,annotation}.
# Splits: test = TEST; val = seeded hold-out of val_fraction of TRAIN (JSON + XML), train = the
# rest (val_fraction: 0 -> all 3,143 TRAIN images, as the paper trained); all = TRAIN + TEST.
_target_: windowcount.datasets.zju.ZjuFacade
root: ${paths.data_dir}/zju
split: train            # train | val | test | all
val_fraction: 0.1
seed: 0
labels: [window]
xml_transposed: true    # CMP format: <x> are rows, <y> columns
on_bad_image: warn
clip_tolerance: 0.02
