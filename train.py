"""Train the window detector:  python train.py [data=cmp] [model=shufflenet_small] [experiment=...]

Sweeps: python train.py -m model.backbone.width=0.5,1.0   |   python train.py -m hparams_search=optuna
See docs/detector.md.
"""
import sys

from windowcount.cli.main import run_task

if __name__ == "__main__":
    sys.exit(run_task("train", sys.argv[1:], prog="train.py"))
