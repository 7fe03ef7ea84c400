# RL Zoo hyperparameters for uavexp/UAVNav-v0: the project's PPO recipe, that of `uavexp-train` with its
# defaults (algo=ppo_tuned, world=urban5 with the lookahead observation, reward=shaped_charge, energy=paper,
# selector=planner, train=default). tests/test_zoo.py checks that they stay the same. Train with:
#   python -m rl_zoo3.train --algo ppo --env uavexp/UAVNav-v0 --gym-packages uavexp \
#       -conf "$(python -c 'import uavexp.zoo; print(uavexp.zoo.hyperparams_path())')"
uavexp/UAVNav-v0:
  n_timesteps: 600000
  n_envs: 64
  policy: MlpPolicy
  normalize: false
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
  # Keyword arguments of the env (any of uavexp.sim.make_config): the recipe's world, setting and reward.
  env_kwargs:
    n_obstacles: 5
    setting: recipe
    reward: shaped_charge
    battery_preset: paper
