# Generic YOLO txt dataset: ROOT/images/<subset>/*.jpg + ROOT/labels/<subset>/<stem>.txt.
# Lines 'class cx cy w h' (or 'class x1 y1 .. x4 y4'), normalised; window_class picks windows.
_target_: windowcount.datasets.yolo.YoloDataset
root: ${paths.data_dir}/yolo
split: train            # train | val | test | all
source: yolo
window_class: 0
split_mode: hash        # hash: seeded 70/10/20 split of images/<subset>; folders: images/<split>
subset: train
images_dir: images
labels_dir: labels
fractions: {train: 0.7, val: 0.1, test: 0.2}
seed: 0
on_bad_image: warn
clip_tolerance: 0.02
