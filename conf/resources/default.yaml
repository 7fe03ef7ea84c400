# Per-job resources asked of a cluster by hydra/launcher=ray, submitit_local and submitit_slurm (README
# "Scaling out"). One PPO job of the recipe uses one core well: its batched env and a 128x128 MLP are small.
cpus_per_job: 1
torch_threads: null   # null: cpus_per_job
mem_gb: 4
timeout_min: 120
