# @package _global_
# The literal reproduction of the paper's Table II: SB3 default PPO, reward = eq. (10),
# trained on random 5-obstacle worlds, evaluated on 1000 episodes each of 0, 5 and 10 obstacles.
#   uavexp-train +experiment=paper_table2            (one seed)
#   uavexp-train -m +experiment=paper_table2 seed=0,1,2
defaults:
  - override /world: urban5
  - override /energy: paper
  - override /reward: paper
  - override /setting: paper
  - override /algo: ppo

train:
  timesteps: 500000
  n_envs: 4
tracking:
  experiment: paper_table2
  description: >-
    The literal reproduction of the paper's Table II: SB3's default PPO, eq. (10) as the reward, eq. (9) as the charge decision, trained on random 5-obstacle worlds and tested on 1000 worlds each of 0, 5 and 10 obstacles.
