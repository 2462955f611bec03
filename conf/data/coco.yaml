# COCO JSON: ann_file (relative to root) with images[].file_name relative to root; category
# "window"; bbox or a 4-point polygon segmentation as the quad; iscrowd: 1 -> ignore.
# ann_file with "{split}" (annotations/{split}.json): one file per split; otherwise the file is
# split 70/10/20 by file_name (seeded), and split=all is the whole file.
_target_: windowcount.datasets.coco.CocoDataset
root: ${paths.data_dir}/coco
split: train            # train | val | test | all
ann_file: annotations.json
category: window
source: coco
fractions: {train: 0.7, val: 0.1, test: 0.2}
seed: 0
on_bad_image: warn
clip_tolerance: 0.02
