# LabelMeFacade (Froehlich, Rodner, Denzler, ICPR 2010): street photos, COCO boxes of the window
# masks. ROOT/images/*.jpg + annotations_{train,test}.json (100 + 745 images; the other 100
# published test images are held out by the maintainers, elsewhere). Both files are pooled and
# re-split by our seeded rule (sha256("<seed>:<file_name>") ranking, 75/10/15, seed 0):
# train 634 / val 84 / test 127 images; split=all = the 845. The val part is the LabelMeFacade
# share of "drone val" (where the detector's threshold is chosen), test is for reporting only.
# Many windows are not labelled (upper floors, far buildings): complete_labels false.
_target_: windowcount.datasets.coco.CocoDataset
_convert_: all
root: ${paths.data_dir}/labelmefacade
split: train            # train | val | test | all
ann_file: [annotations_train.json, annotations_test.json]   # pooled, then hash-split
category: window
source: labelmefacade
fractions: {train: 0.75, val: 0.10, test: 0.15}
seed: 0
on_bad_image: warn
clip_tolerance: 0.02
complete_labels: false  # many windows are left unlabelled
