"""Configs of every task (Hydra), shipped inside the package: `pkg://windowcount.conf`."""
