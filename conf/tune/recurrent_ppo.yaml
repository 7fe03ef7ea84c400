# uavexp-tune's search space for sb3-contrib's RecurrentPPO (`uavexp-tune --algo recurrent_ppo`): PPO's
# (conf/tune/ppo.yaml) and the LSTM's width, as RL Zoo samples it for the recurrent policy.
extends: ppo
algo.kwargs.policy_kwargs.lstm_hidden_size: {choices: [64, 128, 256]}
