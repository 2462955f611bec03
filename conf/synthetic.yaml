# windowcount synthesize out=DIR sequences=N seed=S [facade=procedural|cmp] [...]
# Writes DIR/flight_0000 .. flight_{N-1} (layout: docs/synthetic.md); same seed -> same bytes.
# Every key below overrides the generator's defaults (src/synthetic/*.py dataclasses);
# ranges [lo, hi] are drawn uniformly per facade / flight.
defaults:
  - paths: default
  - _self_
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - override hydra/help: synthesize

task_name: synthetic
out: null               # output folder (required)
sequences: 5            # number of flights
seed: 0                 # flight i is seeded by (seed, i)
facade: procedural      # procedural | cmp (real rectified CMP facades, metric scale below) | spb | labelmefacade
png_compression: 1      # 0-9

procedural:
  storeys: [2, 15]
  storey_height_m: [2.7, 4.0]
  ground_storey_extra_m: [0.0, 0.6]
  width_m: [9.0, 24.0]
  window_width_m: [0.8, 1.8]
  window_gap_m: [0.7, 2.2]
  window_height_frac: [0.42, 0.62]
  sill_height_m: [0.75, 1.0]
  parapet_m: [0.3, 1.2]
  irregular_storey_prob: 0.2
  missing_window_prob: 0.05
  frame_m: [0.04, 0.1]
  mullion_prob: 0.6
  blinds_prob: 0.3
  reflection_prob: 0.7
  door_prob: 0.85
  balcony_prob: 0.3
  recess_prob: 0.15
  ac_unit_prob: 0.4
  pipe_prob: 0.5
  signboard_prob: 0.4
  panel_prob: 0.3
  tree_prob: 0.5
  pole_prob: 0.4
  occluded_threshold: 0.05        # occluded flag: > 5% of the window box hidden
  px_per_m: 100.0                 # texture resolution (frames at 7.5 m: ~123 px/m)
  margin_m: 6.0
  sky_m: 6.0
  test_colour: null               # [r, g, b]: flat test facade (no distractors / effects)

cmp:
  root: ${paths.data_dir}/cmp_facade
  split: all
  window_width_m: 1.2             # metric scale from the median window width ...
  storey_height_m: null           # ... or from the median window-row spacing when set
  min_windows: 4

# street photos as flat facade textures (windows left unlabelled there: complete_labels false);
# split match = the flights' split (train for synthesize, which has no split)
spb:
  root: ${paths.data_dir}/spb_facades
  split: match
  window_width_m: 1.2
  storey_height_m: null
  min_windows: 4

labelmefacade:
  root: ${paths.data_dir}/labelmefacade
  split: match
  window_width_m: 1.2
  storey_height_m: null
  min_windows: 4

flight:
  camera: {width: 960, height: 720, fx: 920.0, fy: 920.0, cx: null, cy: null}   # = windowcount.camera.TELLO_CAMERA (a test checks)
  depth_m: 7.5                    # nominal distance (sequence.yaml)
  depth_error: 0.0                # true mean distance = depth_m * (1 + U(-e, e))
  depth_jitter_m: 0.1
  start_height_m: [0.8, 1.2]
  end_above_roof_m: [-0.3, 0.5]
  step_m: [0.2, 0.5]
  max_frames: 0                   # 0 = climb to the roof
  lateral_start: [0.3, 0.7]
  lateral_drift_m: 0.05
  mount_pitch_deg: -11.5          # pitch_offset_deg (camera vs airframe; negative = looks down)
  mount_error_deg: 0.0
  attitude_mode: tello            # tello (real-flight behaviour) | gimbal (log follows camera)
  pitch_jitter_deg: 3.0           # gimbal mode
  roll_jitter_deg: 1.0
  yaw_jitter_deg: 2.0
  tello_true_jitter_deg: 0.3      # tello mode
  yaw_drift_deg: [1.0, 8.0]
  logged_pitch_probs: [0.25, 0.3, 0.25, 0.15, 0.05]
  seconds_per_frame: [4.0, 12.0]
  noise:
    h_cm: 3.0
    tof_cm: 2.0
    tof_offset_cm: [5.0, 40.0]
    tof_max_cm: 750.0
    baro_m: 0.08
    attitude_deg: 0.3
    accel_mg: 35.0

render:
  degrade: true
  exposure_gain: [0.75, 1.25]
  exposure_jitter: 0.08
  gamma: [0.85, 1.15]
  white_balance: 0.06
  lens_blur_sigma: [0.0, 0.8]
  motion_blur_prob: 0.4
  motion_blur_px: [3, 9]
  noise_sigma: [1.5, 5.0]
  jpeg_prob: 0.7
  jpeg_quality: [55, 92]
  interpolation: linear

hydra:
  output_subdir: null
  run:
    dir: .
