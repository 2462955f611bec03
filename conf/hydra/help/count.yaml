# `windowcount count --help` (and `python count.py --help` in a checkout): only the keys count uses.
app_name: windowcount count
header: |
  windowcount count: count windows and storeys of one UAV flight folder; writes count.json, unique_windows.csv, panorama.png, detections.png
footer: |
  Any key can be overridden with key=value (Hydra); --cfg job prints the whole composed config,
  --hydra-help Hydra's own options.
template: |
  ${hydra.help.header}
  Usage: windowcount count [key=value ...]

  Keys:
    sequence=DIR               flight folder: images/ + myfile.txt or telemetry.csv (required; a bare DIR works too)
    ckpt=PATH                  detector model file (default: the shipped model)
    detections=FILE            CSV image,x1,y1,x2,y2[,score,source] of given boxes: skips the detector
    output_dir=DIR             where the files go (default outputs/count/<date>_<time>)
    mapping=pinhole|paper      facade-plane mapping (paper: Algorithm 1 as published)
    pitch_source=auto|telemetry|fixed|image camera pitch (auto: the one the frames agree on best)
    depth_m=auto|7.0           facade distance in metres (default: sequence.yaml, else estimated)
    heights=visual|telemetry   camera heights (visual: telemetry refined by feature matches)
    postproc=default|off       template-matching post-processing on/off
    score_threshold=0.4        detector operating point
    +predict.window_px=40      one input size per flight so windows come out ~40 px
    camera.fx=... pitch_offset_deg=... camera intrinsics / mount pitch (default: sequence.yaml, else Tello)
    panorama.enabled=false     skip the panorama (detections_sheet.enabled likewise)
    progress=false             no progress bars

  Examples:
    windowcount count ../shared/data/iiith_bakul_uav/sample_seq_data/001_new output_dir=out/bakul1
    windowcount count sequence=DIR detections=boxes.csv mapping=paper pitch_source=fixed

  ${hydra.help.footer}
