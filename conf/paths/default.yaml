# Paths. `data_dir` holds the datasets (cmp_facade/, spb_facades/, iiith_bakul_uav/, zju/,
# iiith/, ...). From a checkout: ../shared/data beside the repo when it exists (env
# FACADE_DATA_DIR overrides), else <repo>/data; caches in the repo. Installed from a wheel:
# ~/.local/share/windowcount/data and ~/.cache/windowcount (src/config.py). Logs and outputs go
# to the run folder (outputs/<task>/<date>_<time>, or output_dir=).
root_dir: ${project_root:}
data_dir: ${default_data_dir:}
cache_dir: ${default_cache_dir:}
checkpoint_dir: ${shipped_checkpoint_dir:}   # the shipped model files, inside the package
default_model: window_detector.safetensors   # the model count, predict, evaluate, calibrate use when none is named:
                                             #   a file in checkpoint_dir (or a path); null, or a folder without it: its first model file, sorted
