# The small CPU/drone-sized model and train.py's default: ShuffleNetV2 0.5, one shared 64-channel trunk with one
# transposed conv and two bilinear-upsample + depthwise-separable stages; focal heatmap loss and
# Newell's exp push (converges much faster than the margin-12 hinge on small data, see
# docs/detector.md), so tags of one window lie within ~1 of each other.
defaults:
  - paper
  - _self_
name: shufflenet_small
backbone:
  width: 0.5
head:
  channels: 64
  num_deconv: 1
  shared: true
codec:
  tag_threshold: 1.0
loss:
  heatmap: focal
  push: exp
  push_weight: 1.0
optim:
  milestones: [45, 55]
epochs: 60
