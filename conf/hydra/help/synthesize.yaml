# `windowcount synthesize --help`: only the keys synthesize uses.
app_name: windowcount synthesize
header: |
  windowcount synthesize: render synthetic UAV flights with exact ground truth (same seed, same bytes)
footer: |
  Any key can be overridden with key=value (Hydra); --cfg job prints the whole composed config,
  --hydra-help Hydra's own options.
template: |
  ${hydra.help.header}
  Usage: windowcount synthesize [key=value ...]

  Keys:
    out=DIR                    output folder (required): DIR/flight_0000 ...
    sequences=5                number of flights
    seed=0                     flight i is seeded by (seed, i)
    facade=procedural|cmp      procedural facades or real rectified CMP facades
    procedural.storeys=[2,15]  facade generator ranges (procedural.*)
    flight.camera.width=960 ... camera, climb, telemetry noise (flight.*)
    render.degrade=true        blur, noise, JPEG (render.*)

  Examples:
    windowcount synthesize out=flights sequences=5 seed=0
    windowcount synthesize out=flights_cmp facade=cmp sequences=2 flight.max_frames=10

  ${hydra.help.footer}
