# Paths. `data_dir` holds the datasets (cmp_facade/, spb_facades/, iiith_bakul_uav/, zju/,
# iiith/, ...). Default: ../shared/data beside the repo when it exists (env FACADE_DATA_DIR
# overrides), else <repo>/data.
root_dir: ${project_root:}
data_dir: ${default_data_dir:}
log_dir: ${paths.root_dir}/logs
cache_dir: ${paths.root_dir}/data_cache
checkpoint_dir: ${paths.root_dir}/checkpoints
