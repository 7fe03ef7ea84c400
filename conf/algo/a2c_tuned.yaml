# A2C tuned by the one protocol of every learned method (experiments/tuning.yaml; the map-free setting, the
# eight benchmark families mixed, tuning seeds 50 and 51, 600k steps, 100 tuning worlds per family from
# 2,000,000): best of 16 trials (11 complete, 5 pruned) with a mean completion of 90.1 % over the families,
# against 84.3 % for trial 0, SB3's defaults. The study's table: experiments/results/tuning/a2c/trials.csv.
#   uavexp-tune --algo a2c --trials 16 --eval-episodes 100 --study a2c +experiment=tuning train.torch_threads=1
name: a2c
policy: MlpPolicy
kwargs:
  policy_kwargs:
    net_arch:
    - 128
    - 128
  learning_rate: 0.00026704044418689155
  n_steps: 5
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0022206357666230097
  vf_coef: 0.6267373445968921
  max_grad_norm: 5.0
  use_rms_prop: true
  normalize_advantage: false
