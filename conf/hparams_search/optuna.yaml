# @package _global_
# Optuna TPE search over the detector's main knobs, maximising val/ap50:
#   python train.py -m hparams_search=optuna [hydra.sweeper.n_trials=20]
defaults:
  - override /hydra/sweeper: optuna

optimized_metric: val/ap50

hydra:
  mode: MULTIRUN
  sweeper:
    _target_: hydra_plugins.hydra_optuna_sweeper.optuna_sweeper.OptunaSweeper
    storage: null
    study_name: window_detector
    n_jobs: 1
    direction: maximize
    n_trials: 20
    sampler:
      _target_: optuna.samplers.TPESampler
      seed: 1234
      n_startup_trials: 5
    params:
      model.optim.lr: interval(0.0002, 0.003)
      model.head.channels: choice(32, 64, 128)
      model.loss.heatmap: choice(l1, mse, focal)
      model.loss.push_weight: interval(0.05, 1.0)
      model.codec.sigma: choice(1.5, 2.0, 2.5)
