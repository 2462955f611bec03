# Algorithm 1 of Patel et al. as published: Y = (h/2 - y) D/f + y_c + H, y_c = -D tan(beta),
# beta = pitch relative to the first frame, X = x in pixels. Assumes the principal point at the
# image centre, negligible roll and yaw, a vertical ascent. Merging/counting as in pinhole.yaml.
defaults:
  - pinhole
  - _self_
method: paper
pitch_source: telemetry
heights: telemetry
lateral: none
