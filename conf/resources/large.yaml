# Bigger jobs (e.g. train.n_envs=64, wider networks, dense worlds): four cores and threads each.
cpus_per_job: 4
torch_threads: null   # null: cpus_per_job
mem_gb: 8
timeout_min: 480
