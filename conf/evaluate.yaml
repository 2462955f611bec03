# python evaluate.py ckpt=PATH data=NAME [data.root=PATH] [data.split=test] [output_dir=DIR]
#   two side by side (Table I "pre-trained" vs "after training"):
#   python evaluate.py ckpt=[A,B] data=cmp      or   ckpts.pretrained=A ckpts.trained=B
# See docs/evaluation.md for every key and the metric definitions.
defaults:
  - paths: default
  - hydra: default
  - data: cmp
  - optional postproc: default     # postproc=off: post-processing returns the model output
  - _self_
  - override hydra/help: evaluate

task_name: evaluate

ckpt: null            # a path, or a list [A, B]; named by file stem
ckpts:                # named checkpoints, in order: ckpts.pretrained=A ckpts.trained=B (+ckpts.other=C)
  pretrained: null
  trained: null
default_ckpt: auto    # when neither ckpt nor ckpts is given: auto = ${paths.default_model} in ${paths.checkpoint_dir}
                      # (a folder without it: its first *.safetensors|*.ckpt|*.pt|*.pth, sorted; as count.py), a path, or null
backend: onnxruntime  # the detector's network runtime: torch | onnxruntime | openvino (optional: pip install openvino==2026.5.0);
                      #   the last two run NAME.onnx beside the model file (exported once when missing, needs torch + onnx)
device: cpu                 # where the network runs: cpu | cuda | auto (cuda when the backend has it: torch's GPU,
                            #   onnxruntime's CUDA provider from onnxruntime-gpu); cuda without one: an error saying so

data:
  split: test         # evaluation split by default; data.split=val|train|all to change

# Builds a detector from a checkpoint path: factory(path) -> object with
# predict(image, **predict) -> Detections.
detector:
  _target_: windowcount.models.detector.WindowDetector.from_checkpoint
  _partial_: true
  # backend, threads: the top-level keys, passed to a factory that takes them (pipelines.detector_loading)
  # +detector.codec.decoder=corners (any codec key): decoding overrides of the model's own codec
predict:
  long_side: null     # a fixed input long side (wins over window_px); null: window_px, else the checkpoint's size
  window_px: 40       # adapt the input size per image so its windows are ~40 px wide (chosen on the val splits); null: off
  flip_tta: false
  tta_scales: null        # multi-scale testing, e.g. [0.8,1,1.2]: a pass at each factor x the size above, merged by NMS
  score_threshold: 0.05   # decode down to here so AP sees the low-score tail (P/R use score_threshold below)

iou_threshold: 0.5    # a detection matches a window at IoU >= this
score_threshold: 0.4  # operating point for precision / recall: the shipped model's best-F1 threshold on the cmp + spb val splits (0.44 / 0.39)
iou_type: quad        # quad: exact polygon IoU of the quads; box: IoU of their axis-aligned boxes
group_by: auto        # rows of the tables: auto (facade_id when facades repeat, else source) | facade_id | source | path | none
coco_per_building: true   # pycocotools AP50 and COCO AP@[.5:.95]/AP75/AR100 for every row (false: only for All)
limit: null           # evaluate only the first N images
n_worst: 8            # overlay images of the worst images (most misses + false positives)
progress: true
threads: null         # the detector backend's CPU threads (null: its default)
output_dir: ${hydra:runtime.output_dir}

# Counting metrics over flights carrying truth.json, each counted by count.py's pipeline:
# python evaluate.py sequences=[DIR1,DIR2] 'counting.count_fn.overrides=["mapping=paper"]'
sequences: []
counting:
  truth_name: truth.json
  count_fn:           # a _partial_ callable DIR -> {"windows", "storeys", "window_to_facade_ratio"}
    _target_: windowcount.pipelines.evaluation.count_for_metrics
    _partial_: true
    output_root: ${output_dir}/counting   # count.json + panorama.png of every flight
    ckpt: null        # null: count.py's default (the shipped model in checkpoints/)
    detections: null  # null: run the detector; ground_truth: the flight's annotated boxes (synthetic)
    overrides: []     # count.py keys for every flight, e.g. [postproc=off, pitch_source=fixed]
