"""Count windows and storeys of a facade from one UAV flight (the same as ``windowcount count``).

    python count.py sequence=DIR [ckpt=PATH] [detections=FILE] [output_dir=OUT]
        [mapping=paper] [pitch_source=auto|telemetry|fixed|image] [depth_m=auto|7.0]

Writes OUT/count.json, OUT/unique_windows.csv and OUT/panorama.png (docs/counting.md);
``python count.py --help`` lists every key.
"""
import sys

from windowcount.cli.main import run_task

if __name__ == "__main__":
    sys.exit(run_task("count", sys.argv[1:], prog="count.py"))
