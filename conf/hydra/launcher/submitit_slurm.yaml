# SLURM through submitit (hydra-submitit-launcher, in the `distributed` extra): one sbatch job per sweep job,
# sized by `resources`. Run from a login node, with a tracking server the compute nodes reach:
#   uavexp-train -m hydra/launcher=submitit_slurm hydra.launcher.partition=cpu tracking=server \
#     tracking.uri=http://LOGIN_NODE:5000 seed=0,1,2,3,4
defaults:
  - _submitit_slurm
  - _self_

cpus_per_task: ${resources.cpus_per_job}
mem_gb: ${resources.mem_gb}
timeout_min: ${resources.timeout_min}
partition: null
# Jobs of one sweep running at once (SLURM array parallelism).
array_parallelism: 64
