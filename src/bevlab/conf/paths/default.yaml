# Relative to the directory the command is started from (the repository root).
root_dir: ${oc.env:PROJECT_ROOT,.}
output_dir: ${paths.root_dir}/outputs
data_dir: ${paths.root_dir}/data
cache_dir: ${paths.data_dir}/cache
