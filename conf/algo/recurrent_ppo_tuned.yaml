# RecurrentPPO tuned by the one protocol of every learned method (experiments/tuning.yaml; the map-free setting,
# the eight benchmark families mixed, tuning seeds 50 and 51, 600k steps, 100 tuning worlds per family from
# 2,000,000): best of 16 trials (15 complete, 1 pruned; a 17th, killed with its session, not counted) with a
# mean completion of 90.7 % over the families, against 47.8 % for trial 0, the recipe's PPO values with an LSTM
# of 128 for actor and critic (conf/algo/recurrent_ppo.yaml). A narrower LSTM (64) for the actor only (the
# critic reads the features), short rollouts of 16 steps. The study's table:
# experiments/results/tuning/recurrent_ppo/trials.csv.
#   uavexp-tune --algo recurrent_ppo --trials 16 --eval-episodes 100 --study recurrent_ppo +experiment=tuning train.torch_threads=1
name: recurrent_ppo
policy: MlpLstmPolicy
kwargs:
  n_steps: 16
  batch_size: 128
  n_epochs: 8
  learning_rate: 0.00015448093359415183
  gamma: 0.99
  gae_lambda: 0.98
  ent_coef: 0.0010010260296069882
  clip_range: 0.1
  policy_kwargs:
    net_arch:
    - 128
    - 128
    lstm_hidden_size: 64
    enable_critic_lstm: false
