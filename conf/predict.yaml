# windowcount predict source=PATH [ckpt=PATH] [postproc=off] [score_threshold=0.4] [output_dir=OUT]
#   source: an image, a folder of images, a glob ('photos/*.jpg') or a video (.mp4 .avi .mov .mkv).
#   Writes OUT/images/ (annotated), OUT/predictions.json (COCO results: the bare list
#   COCO.loadRes reads), OUT/predict.json (the run's record: provenance, the COCO images whose ids
#   predictions.json uses, skipped inputs, counts), OUT/detections.csv (readable by count.py
#   detections=FILE). A bare path works too: windowcount predict PATH.
defaults:
  - paths: default
  - hydra: default
  - postproc: default        # postproc=off: the detector output as is
  - _self_
  - override hydra/help: predict

task_name: predict
source: ???                 # image file, folder, glob pattern or video file
ckpt: null                  # detector model file; null: the shipped model in ${paths.checkpoint_dir}
backend: onnxruntime        # the detector's network runtime: torch | onnxruntime | openvino (optional: pip install openvino==2026.5.0);
                            #   the last two run NAME.onnx beside the model file (exported once when missing, needs torch + onnx)
device: cpu                 # where the network runs: cpu | cuda | auto (cuda when the backend has it: torch's GPU,
                            #   onnxruntime's CUDA provider from onnxruntime-gpu); cuda without one: an error saying so
output_dir: ${hydra:runtime.output_dir}

detector:
  _target_: windowcount.models.detector.WindowDetector.from_checkpoint
  _partial_: true
  # backend: the top-level key, passed to a factory that takes it (pipelines.detector_loading)
  # +detector.codec.decoder=corners (any codec key): decoding overrides of the model's own codec
predict:
  long_side: null           # a fixed input long side (wins over window_px); null: window_px, else the model's size
  window_px: 40             # adapt the input size per image so its windows are ~40 px wide (as evaluate.py); null: off
  flip_tta: false
  tta_scales: null        # multi-scale testing, e.g. [0.8,1,1.2]: a pass at each factor x the size above, merged by NMS
score_threshold: 0.4        # operating point: the shipped model's best-F1 threshold on the val splits (as count.py)

batch_size: 4               # images per network call; with the default window_px: 40 the size adapts per
                            # image, so images go one at a time: batching applies with predict.long_side=N
                            # or predict.window_px=null
video_stride: 1             # videos: every Nth frame
video_output: mp4           # videos (with save_images): mp4, one annotated OUT/<name>_windows.mp4 each; png, a PNG per frame under images/
save_images: true           # OUT/images/<name>: windows drawn, coloured by source
progress: true
verbose: false              # a line per image: its window count and time (ms)
