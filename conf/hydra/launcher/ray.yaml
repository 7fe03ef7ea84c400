# Hydra's Ray launcher (hydra-ray-launcher, in the `distributed` extra), each job reserving `resources`:
#   uavexp-train -m hydra/launcher=ray seed=0,1,2                                  # a Ray cluster started here
#   uavexp-train -m hydra/launcher=ray hydra.launcher.ray.init.address=HOST:6379 ...  # a running cluster
# With an existing cluster, log to a tracking server all nodes reach (tracking=server tracking.uri=http://...).
defaults:
  - _ray
  - _self_

ray:
  init:
    address: null   # null: start a local Ray cluster; "auto" or HOST:PORT: join a running one
    # The plugin asks for a 75 MB object store unless told; null lets Ray choose (and joining a cluster needs null).
    object_store_memory: null
  remote:
    num_cpus: ${resources.cpus_per_job}
    # One job per worker process: its torch threads and MLflow state end with it.
    max_calls: 1
