# python count.py sequence=DIR [ckpt=PATH] [detections=FILE] [output_dir=OUT]
#   mapping=paper (Algorithm 1 as published) | method=paper, pitch_source=telemetry|fixed|image|auto,
#   depth_m=auto|7.0. See docs/counting.md for every key.
defaults:
  - paths: default
  - hydra: default
  - mapping: pinhole
  - postproc: default        # postproc=off: the detector output as is
  - _self_
  - override hydra/help: count

task_name: count
sequence: ???               # flight folder (images/ + telemetry, see docs/counting.md)
detections: null            # CSV of per-frame boxes: skips the detector
corrections: null           # JSON {"remove": [ids], "add": [{"frame": NAME, "box": [x1, y1, x2, y2]}]} (report.html saves it):
                            #   the flight counted again without those windows and with those boxes (docs/counting.md)
ckpt: null                  # detector checkpoint; null: the shipped model in ${paths.checkpoint_dir}
backend: onnxruntime        # the detector's network runtime: torch | onnxruntime | openvino (optional: pip install openvino==2026.5.0);
                            #   the last two run NAME.onnx beside the model file (exported once when missing, needs torch + onnx)
device: cpu                 # where the network runs: cpu | cuda | auto (cuda when the backend has it: torch's GPU,
                            #   onnxruntime's CUDA provider from onnxruntime-gpu); cuda without one: an error saying so
output_dir: ${hydra:runtime.output_dir}   # checked writable first; a rerun removes the earlier count.json, CSVs, *.png, report.html (+ report/), exports

method: null                # null: mapping.method
pitch_source: null          # null: mapping.pitch_source
depth_m: null               # metres (0 < D <= 100); null: sequence.yaml, else auto; auto: estimated from the flight
telemetry: null             # telemetry file (overrides sequence.yaml / auto-detection)
frame_times: null           # CSV image,time_s for raw Tello state logs with timestamps
camera: {width: null, height: null, fx: null, fy: null, cx: null, cy: null}   # null: sequence.yaml, else windowcount.camera.TELLO_CAMERA (960x720, f=920)
pitch_offset_deg: null      # camera pitch vs airframe; null: sequence.yaml, else -11.5
facade: {width_m: null, height_m: null}   # facade size for the window-to-facade ratio (null: swept extent)
heights: null               # null: mapping.heights (visual | telemetry)
lateral: null               # null: mapping.lateral (visual | none)
video:                      # sequence=VIDEO (DJI_0001.MP4 + DJI_0001.SRT beside it, or telemetry=FILE): frames written to OUT/video_frames/
  step_m: 0.3               # a frame each time the SRT height has moved this much (the climb, evenly spaced) ...
  search: 6                 # ... the sharpest of it and the next frames (variance of the Laplacian)
  max_frames: 300           # at most this many (the step grows to fit)
max_frames: 600             # a flight of more frames is counted on this many, evenly spaced (a warning says so); null: all
missing_telemetry: interpolate   # interpolate | skip frames without a telemetry line

depth:                      # depth_m=auto
  min_dh_m: 0.4
  max_dh_m: 2.5
  max_gap: 4
  fallback_m: 7.0           # used (with a warning) when the flight gives no estimate
  orb_features: 1000        # ORB keypoints per frame for the matches (depth, visual heights); 1500 before issue 17
attitude:                   # pitch_source=image (auto's image candidate): the frames' line segments (LSD)
  line_max_side: 640        # LSD on frames downscaled to this long side; 960 before issue 17 (same counts, half the cost)
frame_workers: null         # threads decoding frames ahead and finding their segments / features (null: 3;
                            #   0: none); the results do not depend on it

detector:
  _target_: windowcount.models.detector.WindowDetector.from_checkpoint
  _partial_: true
  # backend: the top-level key, passed to a factory that takes it (pipelines.detector_loading)
  # +detector.codec.decoder=corners (any codec key): decoding overrides of the model's own codec
predict: {}
score_threshold: 0.4          # operating point: the shipped model's best-F1 threshold on the val splits
peak_threshold: 0.15          # weaker detector peaks (>= this, < score_threshold) kept from the same pass: the
                              #   fusion looks them up where a window is expected but was not found (mapping.redetection)

detections_sheet:           # OUT/detections.png: the frames with their windows, coloured by source
  enabled: true
  cols: 5
  cell: 384
  max_frames: 60            # at most this many frames (evenly spaced, the count noted on it); null: every frame
panorama:                   # OUT/panorama.png: built frame by frame, never all frames in memory
  enabled: true
  px_per_m: 40.0
  max_side: 6000            # longest side in pixels (px_per_m lowered to fit): bounds its memory
report:                     # OUT/report.html: the page a person checks and corrects the count on (pictures under OUT/report/)
  enabled: true
  frame_side: 480           # px, long side of each frame on the page (drawn on by hand to add a window)
  crop_side: 200            # px, long side of a window's crops (its three best views)
exports:                    # beside count.json: facade.dxf (elevation, metres), facade.ifc (IFC4), building.csv (one row)
  dxf: true
  ifc: true
  csv: true
progress: true
