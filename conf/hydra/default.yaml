# Run folders: outputs/<task>/<date>_<time>, sweeps: multirun/<task>/<date>_<time>/<job>.
run:
  dir: outputs/${task_name}/${now:%Y-%m-%d}_${now:%H-%M-%S}
sweep:
  dir: multirun/${task_name}/${now:%Y-%m-%d}_${now:%H-%M-%S}
  subdir: ${hydra.job.num}
job:
  chdir: false
