# Simulated detector error levels of benchmarks/counting_fusion.py: each level is an ErrorModel
# (src/synthetic/detector_errors.py; keys not listed keep its defaults, unknown keys are an error).
# Fixed here so that tuning (seeds 0-49) and the report (seeds 100-149) use the same levels.

perfect: {}                    # the annotated boxes, clipped to the image

realistic: &realistic
  miss_rate: 0.25              # a quarter of the true boxes missed ...
  weak_peak_rate: 0.5          # ... half of those still a low-score peak (re-detection can use it)
  jitter: 0.05                 # box edges +- 5% of the box size
  false_per_frame: 0.2         # one false window-sized box on plain wall every 5 frames
  false_peak_per_frame: 0.5    # low-score peaks at random places

realistic_second_plane:
  <<: *realistic
  second_plane: 1.0            # every flight also sees a neighbouring building's windows ...
  second_plane_depth_factor: 1.6   # ... 1.6 x as far away as the facade

persistent:                    # the real flights' confident errors (issue 32), on top of realistic:
  <<: *realistic
  setback_openings: 1.0        # an opening set back 0.8-2 m from the wall (recessed balcony, corridor) ...
  doorways: 0.5                # ... a doorway on the ground floor ...
  persistent_hit_rate: 0.85    # ... each detected in 85% of the frames it is in view, at a window's score
  persistent_miss_rate: 0.1    # a tenth of the windows missed in 80% of their frames
