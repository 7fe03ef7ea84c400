# uavexp-tune's search space for sb3-contrib's RecurrentPPO (`uavexp-tune --algo recurrent_ppo`): PPO's
# (conf/tune/ppo.yaml), the LSTM's width and whether the critic has an LSTM of its own (else it reads the
# features), as RL Zoo samples them for the recurrent policy (rl_zoo3/hyperparams_opt.py, sample_ppo_lstm_params).
extends: ppo
algo.kwargs.policy_kwargs.lstm_hidden_size: {choices: [64, 128, 256]}
algo.kwargs.policy_kwargs.enable_critic_lstm: {choices: [true, false]}
