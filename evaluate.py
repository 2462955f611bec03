"""Evaluate window detectors: the paper's Tables I and II, metrics.json, PR curve, overlays.

python evaluate.py ckpt=PATH data=NAME [data.root=PATH] [data.split=test] [output_dir=DIR]
python evaluate.py ckpts.pretrained=A ckpts.trained=B data=cmp
(see docs/evaluation.md)
"""
import sys

from windowcount.cli.main import run_task

if __name__ == "__main__":
    sys.exit(run_task("evaluate", sys.argv[1:], prog="evaluate.py"))
