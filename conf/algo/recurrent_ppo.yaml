# sb3-contrib's RecurrentPPO (an LSTM of 128 before the recipe's two layers of 128) with the recipe's PPO
# hyperparameters (conf/algo/ppo_tuned.yaml): a policy that can remember the obstacles it has sensed.
name: recurrent_ppo
policy: MlpLstmPolicy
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
    lstm_hidden_size: 128
