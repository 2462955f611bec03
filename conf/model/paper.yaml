# Li et al. 2020 exactly: ShuffleNetV2 1.0 + two separate heads of 3 x [ConvTranspose 4x4 s2,
# 256 ch, BN, ReLU] + 1x1 conv (5 heatmap, 4 tag channels), stride 4, input long side 384.
# 13.8 M parameters, 91% in the heads. Adam 1e-3, MultiStepLR at 90 and 110, 120 epochs.
_target_: windowcount.models.lit_module.WindowDetectorModule
_convert_: all
name: paper
backbone:
  name: shufflenet_v2
  width: 1.0
  weights: null        # a local torchvision ShuffleNetV2 state dict (.pth/.safetensors), or null
head:
  channels: 256
  num_deconv: 3
  shared: false
  neck: none                 # none (the paper) | fpn: fuse stride 4/8/16 backbone maps (model=lite0_fpn)
  offsets: false             # true: + 8-channel corner-offset map read at center peaks
codec:
  input_long_side: 384
  pad_multiple: 32
  stride: 4
  sigma: 2.0
  max_objects: 512
  peak_threshold: 0.1
  top_k: 300
  nms_kernel: 3
  subpixel: true
  tag_threshold: 3.0
  geometric_check: true
  distance_weight: 0.01      # grouping tie-breaker per map cell
  missing_corner: complete   # drop | complete
  center_threshold: 0.5      # heatmap fusion (Li et al.)
  score_threshold: 0.3
  nms_iou: 0.5
  decoder: corners           # corners (the paper's tag grouping) | center | fusion (need head.offsets)
  snap_radius: 0.25          # center decoder: snap corners to corner peaks within 0.25 x window size
loss:
  heatmap: l1                # l1 (Li et al.) | mse | focal
  heatmap_weight: 1.0
  pull_weight: 1.0
  push_weight: 1.0
  push: hinge                # hinge (Li et al., expected distance push_margin) | exp (Newell et al.)
  push_margin: 12.0
  push_sigma: 1.0
  offset_weight: 0.1         # corner-offset L1 (only with head.offsets)
distill:                     # heatmap distillation: a trained model's heatmaps as soft targets beside the labels
  teacher: null              # a model file (.safetensors + yaml, or .ckpt) with the same stride and heatmaps; null = off
  weight: 1.0                # weight of its term (squared error per labelled window) in the loss
optim:
  lr: 1.0e-3
  weight_decay: 0.0
  backbone_lr_scale: 1.0     # the backbone's rate = lr x this (a fine-tune may keep the source backbone with < 1)
  milestones: [90, 110]
  gamma: 0.1
epochs: 120
channels_last: true
compile_training: false    # true: torch.compile the training forward (experiment=paper_source here: 1.1-1.2x after 1-2 min of compiling; needs a C++ compiler, else trains eagerly with a warning)
val_flip_tta: false
val_score_threshold: 0.5
log_images: 4
