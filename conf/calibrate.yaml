# windowcount calibrate ckpt=PATH data=NAME data.split=val [output_dir=DIR]
#   The operating score threshold of best F1 on a labelled validation set, per source and pooled,
#   beside AP50 and P / R / F1 at the current threshold (score_threshold). Writes calibration.json
#   and calibration.md. Validation splits only (allowed_splits); flights without labels are refused.
defaults:
  - paths: default
  - hydra: default
  - data: rectified     # cmp + spb (one row each, and pooled)
  - _self_
  - override hydra/help: calibrate

task_name: calibrate

ckpt: null            # one model file; null: default_ckpt
default_ckpt: auto    # auto = the shipped model in ${paths.checkpoint_dir} (as evaluate), a path, or null
backend: onnxruntime  # the detector's network runtime: torch | onnxruntime | openvino (optional: pip install openvino==2026.5.0);
                      #   the last two run NAME.onnx beside the model file (exported once when missing, needs torch + onnx)
device: cpu                 # where the network runs: cpu | cuda | auto (cuda when the backend has it: torch's GPU,
                            #   onnxruntime's CUDA provider from onnxruntime-gpu); cuda without one: an error saying so

data:
  split: val          # a threshold is chosen on a validation split
allowed_splits: [val] # data.split must be one of these (never test)

# Builds a detector from a checkpoint path: factory(path) -> object with
# predict(image, **predict) -> Detections.
detector:
  _target_: windowcount.models.detector.WindowDetector.from_checkpoint
  _partial_: true
  backend: ${backend}
  threads: ${threads}
predict:              # as evaluate.yaml, so the threshold is chosen at the regime it is used in
  long_side: null     # a fixed input long side (wins over window_px)
  window_px: 40       # adapt the input size per image so its windows are ~40 px wide; null: off
  flip_tta: false
  tta_scales: null        # multi-scale testing, e.g. [0.8,1,1.2]: a pass at each factor x the size above, merged by NMS
  score_threshold: 0.05   # decode down to here: every threshold above it is a candidate
  # +predict.tiles.tile_scale=2.0: the opt-in tiled small-window pass (WindowDetector TileConfig)

iou_threshold: 0.5    # a detection matches a window at IoU >= this (AP50)
score_threshold: 0.4  # the current operating threshold (evaluate.py, count.py), reported beside the best
iou_type: quad        # quad | box
limit: null           # only the first N images
progress: true
threads: null         # the detector backend's CPU threads (null: its default)
output_dir: ${hydra:runtime.output_dir}
