name: lite0_fpn
backbone:
  name: efficientnet_lite0
  width: 0.5
  weights: null
head:
  channels: 64
  num_deconv: 1
  shared: true
  neck: fpn
  offsets: true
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
  tag_threshold: 1.0
  geometric_check: true
  distance_weight: 0.01
  missing_corner: complete
  center_threshold: 0.5
  score_threshold: 0.3
  nms_iou: 0.5
  decoder: center
  snap_radius: 0.25
  label_region_margin: 0.5
channels_last: true
