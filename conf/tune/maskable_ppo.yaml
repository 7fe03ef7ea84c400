# uavexp-tune's search space for sb3-contrib's MaskablePPO (`uavexp-tune --algo maskable_ppo`): PPO's
# (conf/tune/ppo.yaml), as the masked policy has PPO's update.
extends: ppo
