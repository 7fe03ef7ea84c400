# submitit's local executor (hydra-submitit-launcher, in the `distributed` extra): each job a process on this
# machine, with SLURM's job model (folders, timeouts); the way to try a SLURM sweep before submitting it.
#   uavexp-train -m hydra/launcher=submitit_local seed=0,1
defaults:
  - _submitit_local
  - _self_

cpus_per_task: ${resources.cpus_per_job}
mem_gb: ${resources.mem_gb}
timeout_min: ${resources.timeout_min}
