# Paths. `data_dir` holds the datasets (cmp_facade/, spb_facades/, iiith_bakul_uav/, zju/,
# iiith/, ...). From a checkout: ../shared/data beside the repo when it exists (env
# FACADE_DATA_DIR overrides), else <repo>/data; caches and logs in the repo. Installed from a
# wheel: ~/.local/share/windowcount/data, ~/.cache/windowcount, ./logs (src/config.py).
root_dir: ${project_root:}
data_dir: ${default_data_dir:}
log_dir: ${default_log_dir:}
cache_dir: ${default_cache_dir:}
checkpoint_dir: ${shipped_checkpoint_dir:}   # the shipped model files, inside the package
