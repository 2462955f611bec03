# Beyond the paper: ImageNet EfficientNet-Lite0 + a feature-pyramid neck (stride 4/8/16/32 fused
# into the stride-4 output, 64 channels) + the corner-offset head, decoded from center peaks with
# corners snapped to corner peaks (decoder=center; fusion adds the paper's tag-grouped corners,
# corners is the paper's decoder alone). Corner and center heatmaps and identity tags are trained
# exactly as in model=paper. The shipped model (checkpoints/README.md).
defaults:
  - efficientnet_lite0
  - _self_
name: lite0_fpn
head:
  channels: 64
  neck: fpn
  offsets: true
codec:
  decoder: center      # chosen on the val splits: center 0.864 / 0.886, fusion 0.857 / 0.876, corners 0.359 / 0.308 (cmp / spb val AP50, 640 px)
loss:
  offset_weight: 0.1
