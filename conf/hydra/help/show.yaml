# `windowcount show --help`: only the keys show uses.
app_name: windowcount show
header: |
  windowcount show: a contact sheet of a dataset's images with their windows (corners coloured)
footer: |
  Any key can be overridden with key=value (Hydra); --cfg job prints the whole composed config,
  --hydra-help Hydra's own options.
template: |
  ${hydra.help.header}
  Usage: windowcount show [key=value ...]

  Keys:
    data=NAME                  dataset (as for stats); data.root=PATH, data.split=...
    n=8                        images on the sheet (spread evenly)
    out=FILE.png               output image
    cols=4 cell=400            layout: columns, cell size in px
    shuffle=true seed=0        a seeded random choice instead

  Examples:
    windowcount show data=cmp n=8 out=cmp.png
    windowcount show data=real n=8 shuffle=true seed=3 out=real.png

  ${hydra.help.footer}
