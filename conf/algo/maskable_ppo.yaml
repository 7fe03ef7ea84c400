# sb3-contrib's MaskablePPO with the recipe's PPO hyperparameters (conf/algo/ppo_tuned.yaml): the moves whose
# segment would touch a box (the lookahead's box-touch bits) are masked out of the policy's choices.
name: maskable_ppo
kwargs:
  n_steps: 64
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs:
    net_arch: [128, 128]
