# IIIT-H window dataset: ROOT/{images,annotation}, LabelMe 4-point polygons or 2-point rectangles.
# Facade id = building from the file-name prefix: Bakul B, Vindhya V, NFQ/New Faculty Quarters N,
# OBH O, Anand Niwas A (case-insensitive). Split: seeded 70/10/20 by file.
_target_: windowcount.datasets.iiith.IiithWindows
root: ${paths.data_dir}/iiith
split: train            # train | val | test | all
buildings: null         # e.g. [B] to keep only Bakul
unknown_building: error # error | stem (use the file stem as facade id, with a warning)
fractions: {train: 0.7, val: 0.1, test: 0.2}
seed: 0
labels: [window]
on_bad_image: warn
clip_tolerance: 0.02
