# `windowcount stats --help`: only the keys stats uses.
app_name: windowcount stats
header: |
  windowcount stats: print one JSON line of dataset statistics (annotations only)
footer: |
  Any key can be overridden with key=value (Hydra); --cfg job prints the whole composed config,
  --hydra-help Hydra's own options.
template: |
  ${hydra.help.header}
  Usage: windowcount stats [key=value ...]

  Keys:
    data=NAME                  dataset (cmp, spb, yolo, coco, zju, iiith, combined, rectified, real, synthetic)
    data.root=PATH             dataset folder (default under paths.data_dir)
    data.split=all|train|val|test split (default all)
    data.ann_file=FILE         coco: the annotation file

  Examples:
    windowcount stats data=cmp
    windowcount stats data=coco data.root=DIR data.ann_file=instances.json

  ${hydra.help.footer}
