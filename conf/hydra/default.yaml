# Run folders: outputs/<task>/<date>_<time>, or exactly output_dir= when given (then nothing is
# created in the working folder); sweeps: multirun/<task>/<date>_<time>/<job>.
run:
  dir: ${run_dir:${hydra.overrides.task},'outputs/${task_name}/${now:%Y-%m-%d}_${now:%H-%M-%S}'}
sweep:
  dir: multirun/${task_name}/${now:%Y-%m-%d}_${now:%H-%M-%S}
  subdir: ${hydra.job.num}
job:
  name: ${task_name}   # the log file is <task>.log
  chdir: false
