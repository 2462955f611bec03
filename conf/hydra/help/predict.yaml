# `windowcount predict --help`: only the keys predict uses.
app_name: windowcount predict
header: |
  windowcount predict: detect windows in an image, a folder, a glob or a video; writes images/ (annotated), predictions.json (COCO results), predict.json (the run's record), detections.csv
footer: |
  Any key can be overridden with key=value (Hydra); --cfg job prints the whole composed config,
  --hydra-help Hydra's own options.
template: |
  ${hydra.help.header}
  Usage: windowcount predict [key=value ...]

  Keys:
    source=PATH                image, folder of images, glob ('dir/*.jpg') or video .mp4|.avi|.mov|.mkv (required; a bare PATH works too)
    ckpt=PATH                  detector model file (default: the shipped model)
    output_dir=DIR             where the files go (default outputs/predict/<date>_<time>)
    score_threshold=0.4        detector operating point: windows below it are dropped
    postproc=default|off       template-matching post-processing on/off
    predict.long_side=640      fixed network input long side (wins over window_px)
    predict.window_px=40       adapt the input size per image so windows are ~40 px (null: the model's size)
    predict.flip_tta=true      average with the horizontally flipped image
    'predict.tta_scales=[0.8,1,1.2]'  multi-scale testing: a pass at each factor x the input size, merged by NMS
    batch_size=4               images per network call; only with predict.long_side=N or predict.window_px=null
                               (the default window_px=40 sizes each image apart: one image a call)
    video_stride=5             videos: every 5th frame
    save_images=false          no annotated images (JSON and CSV only)
    progress=false             no progress bar

  Examples:
    windowcount predict ../shared/data/cmp_facade/base/cmp_b0001.jpg output_dir=out/one
    windowcount predict 'photos/*.jpg' postproc=off predict.long_side=640 batch_size=8

  ${hydra.help.footer}
