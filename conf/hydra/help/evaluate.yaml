# `windowcount evaluate --help` (and `python evaluate.py --help` in a checkout): only the keys evaluate uses.
app_name: windowcount evaluate
header: |
  windowcount evaluate: Table I (AP, P, R per building) and Table II (accuracy before/after post-processing), COCO AP; writes metrics.json, tables, PR curve, overlays
footer: |
  Any key can be overridden with key=value (Hydra); --cfg job prints the whole composed config,
  --hydra-help Hydra's own options.
template: |
  ${hydra.help.header}
  Usage: windowcount evaluate [key=value ...]

  Keys:
    ckpt=PATH or [A,B]         model file(s) to evaluate (default: the shipped model; a bare PATH works too)
    ckpts.pretrained=A ckpts.trained=B Table I's two columns
    data=NAME                  dataset (default cmp); data.root=PATH, data.split=test|val|train|all
    output_dir=DIR             where the files go (default outputs/evaluate/<date>_<time>)
    predict.long_side=640      fixed input size (default: adaptive, windows ~40 px)
    postproc=default|off       Table II's post-processing
    iou_threshold=0.5 score_threshold=0.4 match IoU; operating point of P and R
    group_by=auto|facade_id|source|path|none rows of the tables
    limit=N                    only the first N images
    sequences=[DIR,...]        counting metrics over flights with truth.json

  Examples:
    windowcount evaluate data=cmp
    windowcount evaluate ckpts.pretrained=PRETRAINED.safetensors ckpts.trained=TRAINED.safetensors data=spb predict.long_side=640

  ${hydra.help.footer}
