# Post-processing: template matching of detected windows along their storey + NMS merge
# (paper section III-A2). Build with hydra.utils.instantiate(cfg.postproc).
_target_: windowcount.postproc.post_processor.PostProcessor
enabled: true
angles: [-2.5, 0.0, 2.5]        # template rotations, degrees (cv2: positive = counter-clockwise)
match_threshold: 0.65           # TM_CCOEFF_NORMED score a peak must reach
nms_iou: 0.3                    # a candidate with IoU above this with a kept window is a duplicate
max_overlap: 0.5                # ... or with more than this fraction of its own area on one
padding: 0.15                   # wall kept around a window in its template, fraction of its w/h
min_template_size: 4            # px; windows with a smaller (clipped) side are not used as templates
strip_margin: 0.25              # strip = rows of the padded window +- this x window height
scales: [1.0]                   # scale search, e.g. [0.9, 1.0, 1.1] for windows changing size
peak_window: 1.0                # local-maximum neighbourhood, fraction of the template size (windows cannot be closer)
match_side: 32                  # >0: large templates matched downscaled to this shorter side (px), then re-located; 0 = off
refine_side: 64                 # ... re-located where the template's shorter side is this (px); 0 = at full resolution
max_candidates_per_template: 200  # strongest peaks kept per template and scale
templates_per_storey: 0         # >0: only the N best-scoring windows of a storey are templates (speed; costs recall)
min_contrast: 0.5               # drop matches whose gray std is < this x their source window's (faint wall patterns); 0 = off
known_iou: 0.5                  # peaks on an input window (IoU above this) dropped early: duplicates; null keeps them
workers: 1                      # threads matching a frame's templates at once (same result); 2 gave no gain on 2 cores
