# Middle ground: ShuffleNetV2 1.0, one shared 128-channel trunk of 2 transposed convs + 1 upsample stage.
defaults:
  - paper
  - _self_
name: light
head:
  channels: 128
  num_deconv: 2
  shared: true
loss:
  heatmap: focal
  push: exp
  push_weight: 1.0
codec:
  tag_threshold: 1.0
