"""Command line: `windowcount TASK key=value ...` and the per-task Hydra entry points."""
