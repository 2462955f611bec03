name: paper
backbone:
  name: shufflenet_v2
  width: 1.0
  weights: null
head:
  channels: 256
  num_deconv: 3
  shared: false
  neck: none
  offsets: false
codec:
  input_long_side: 384
  pad_multiple: 32
  stride: 4
  sigma: 2.0
  max_objects: 512
  peak_threshold: 0.2
  top_k: 300
  nms_kernel: 3
  subpixel: true
  tag_threshold: 1.0
  geometric_check: true
  distance_weight: 0.1
  missing_corner: complete
  center_threshold: 0.1
  score_threshold: 0.3
  nms_iou: 0.5
  decoder: corners
  snap_radius: 0.25
  weak_peak_threshold: 0.15
channels_last: true
