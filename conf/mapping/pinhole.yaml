# Vertical plane mapping, exact: ray-plane intersection with the camera's full rotation,
# principal point and mount pitch; metric X and Y. Keys: src/mapping/counting.py CountParams.
method: pinhole
pitch_source: auto          # telemetry | fixed | image | auto (the candidates below, the one whose frames agree best)
auto_candidates: [fixed, telemetry, image]   # image: ~0.1 s per frame (line segments)
heights: visual             # visual: logged heights corrected by the climb seen between frames (the Tello's
                            #   barometric height drifts above its ToF range); telemetry: as logged
lateral: visual             # visual: sideways drift from the same image matches (with heights=visual); none: vertical ascent
merge_iou: 0.15             # a box joins a window when IoU > this on the plane
contain_threshold: 0.6      # ... a border-cut box also when this much of it lies inside the window
min_frames: 1               # windows seen in fewer frames are dropped
count_truncated_only: false # count windows only ever seen cut by the image border
border_px: 1.5              # a box this close to the image edge is "cut"
register: false             # shift frames onto each other by their windows (experimental; off: it hurt on synthetic flights)
register_max_shift: 0.5     # bound, fraction of the median window size
storey_overlap: 0.3         # windows whose vertical extents overlap this much (of the smaller) share a storey
# multi-view fusion (src/mapping/fusion.py, docs/counting.md): every window projected back into
# every frame; counted by its visibility support. fusion: false reproduces the per-frame merge.
fusion: true
redetection: true           # low-score detector peaks (score >= peak_threshold of count.yaml) where a window is expected
min_support: 0.5            # detections / expected views (chosen on synthetic seeds 0-49: benchmarks/counting_fusion.py)
min_detections: 2           # ... and this many frames (fewer when fewer views were expected)
view_fraction: 0.5          # a window is expected in a frame when this share of it is inside the image
redetect_iou: 0.3           # a peak re-detects a window when their facade boxes overlap this much
partial_min_fraction: 0.45  # a window only ever seen cut counts when this share of it was in view
partial_size_tolerance: 0.35   # ... and its uncut sizes are within this of its row's windows
offplane_max_slope: 0.25    # a window moving this many metres on the plane per metre of camera motion is not on the facade
offplane_min_span_m: 0.6    # camera motion needed to judge it
low_support_below: 0.65     # counted windows under this support are flagged low_support (and warned)
duplicate_iou: 0.3          # counted windows overlapping this much and never in one frame together are one (pieces of a cut window)
piece_tolerance: 0.35       # pieces of one window only ever seen cut (the merge left them apart) are joined when their known edges lie within this x the typical window size
# depth from parallax (src/mapping/parallax.py): tracks of boxes frame to frame, each frame's own error taken out
parallax: true
parallax_margin_m: 1.0      # a window this much behind or in front of the facade (an outlier among its windows) is off_plane ...
parallax_z: 3.0             # ... and this many standard errors off the facade's drift
parallax_min_boxes: 6       # a window's depth needs this many boxes ...
parallax_min_span_m: 1.5    # ... over this much climb
# facade verification (src/mapping/verification.py): the window lattice, doors
verify: true
lattice_column_tolerance: 0.5   # window centres closer than this x the median width share a column (a column: windows in 2 storeys)
lattice_size_tolerance: 0.45    # a window this far off the median size is unlike the facade's; off every column, unlike and weakly supported: off_lattice
door_height_ratio: 1.2      # a door: this much taller than its row's windows ...
door_drop: 0.4              # ... and its bottom this much (x their height) below theirs
lattice_cell_min_support: 0.3   # a candidate left out for low support in an empty lattice cell (alike, in a column and a row) counts from this support ...
lattice_cell_min_detections: 5  # ... and this many frames (flagged cell_filled, warned)
