# Beyond the paper: ImageNet EfficientNet-Lite0 + a feature-pyramid neck (stride 4/8/16/32 fused
# into the stride-4 output, 64 channels) + the corner-offset head, decoded from center peaks with
# corners snapped to corner peaks and merged with the paper's tag-grouped corners (decoder=fusion).
# Corner heatmaps, center heatmap and identity tags are trained exactly as in model=paper.
defaults:
  - efficientnet_lite0
  - _self_
name: lite0_fpn
head:
  channels: 64
  neck: fpn
  offsets: true
codec:
  decoder: fusion
loss:
  offset_weight: 0.1
