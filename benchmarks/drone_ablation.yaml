# Ablations of experiment=drone_fpn (issue 14), run by benchmarks/drone_ablation.py; each variant
# changes one part of the recipe, seeds 1 and 2 (one 8-epoch seed swings by ~0.1 from scratch).
# All fine-tune the previous shipped model; val AP50 is train.py's on data=drone val at 384 px.
seeds: [1, 2]
common: [experiment=drone_fpn]
variants:
  # the new data only: old augmentation (train.yaml's), every label trained as in the old recipes
  data_only:
    - model.loss.incomplete_negative_weight=1.0
    - datamodule.augment.window_width=[12,100]
    - datamodule.augment.cut_labels=full
    - datamodule.augment.drone_p=0
    - datamodule.augment.affine_p=0.7
    - datamodule.augment.rotate=15
    - datamodule.augment.scale=[0.85,1.15]
    - datamodule.augment.shift=0.1
    - datamodule.augment.perspective_p=0.4
    - datamodule.augment.blur_p=0.2
    - datamodule.augment.color_p=0.8
    - datamodule.augment.brightness=0.3
    - datamodule.augment.contrast=0.3
    - datamodule.augment.hue=0.05
    - datamodule.augment.motion_blur_p=0
    - datamodule.augment.defocus_p=0
    - datamodule.augment.overcast_p=0
    - datamodule.augment.low_contrast_p=0
    - datamodule.augment.noise_p=0
    - datamodule.augment.compress_p=0
    - datamodule.augment.exposure_p=0
  # + drone views, visible-part labels and degradations; unlabelled windows still background
  drone_aug:
    - model.loss.incomplete_negative_weight=1.0
  # + the incomplete-label loss: the whole recipe
  full: []
  # the recipe without the synthetic flights over spb / LabelMeFacade photos (their draws go to the other parts)
  no_texture_flights:
    - data.weights.uav_spb=0
    - data.weights.uav_labelmefacade=0
