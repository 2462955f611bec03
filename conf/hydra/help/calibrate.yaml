# `windowcount calibrate --help`: only the keys calibrate uses.
app_name: windowcount calibrate
header: |
  windowcount calibrate: the score threshold of best F1 on a labelled val split, per source and pooled, with AP50 and P/R/F1 at the current threshold; writes calibration.json + calibration.md
footer: |
  Any key can be overridden with key=value (Hydra); --cfg job prints the whole composed config,
  --hydra-help Hydra's own options.
template: |
  ${hydra.help.header}
  Usage: windowcount calibrate [key=value ...]

  Keys:
    ckpt=PATH                  model file (default: the shipped model; a bare PATH works too)
    data=NAME                  labelled dataset (default rectified = cmp + spb); data.split=val (only val is allowed)
    output_dir=DIR             where the files go (default outputs/calibrate/<date>_<time>)
    predict.long_side=384      fixed input size (default: adaptive, windows ~40 px, as evaluate)
    score_threshold=0.4        the current operating threshold, reported beside the best
    iou_threshold=0.5          match IoU (AP50)
    limit=N                    only the first N images

  Examples:
    windowcount calibrate data=rectified data.split=val
    windowcount calibrate ckpt=model.safetensors data=cmp data.split=val predict.long_side=640

  ${hydra.help.footer}
