# @package _global_
# One policy for every world family (issue: learning beyond the hand rule, goal 3), in the benchmark's
# MLflow experiment and on its test worlds (experiments/benchmark.yaml: 8,000,000+, 600k steps): PPO with the
# tuning protocol's values (ppo_protocol, chosen on this same mixture of the eight families) trained in the
# map-free setting on the mixture (64 worlds, 8 of each, sensed alike: train.worlds), 3 training seeds, with
# the memory observation (world.observation=memory: the lookahead plus the UAV's own track, no map), which
# completed more than the lookahead alone on each of the four families measured on their tuning worlds
# (experiments/levers.yaml, experiments/results/levers/);
# and the leave-one-family-out runs, trained on the mixture less one family (train.leave_out) and tested on
# that family only. The job's own world (urban5) is where each run is tested at the end of its training;
# experiments/benchmark_retest.py tests the generalist on every family of its mixture and each
# leave-one-out run on the family it left out; uavexp-report places them (columns "generalist" and
# "generalist (family left out)", and the leave-one-out table).
#   uavexp-train -m +experiment=generalist hydra/launcher=joblib hydra.launcher.n_jobs=2 train.torch_threads=1
#   uavexp-train -m +experiment=generalist train.leave_out=null    (the generalist only: 3 runs)
# The shipped generalist (uavexp.load_policy("generalist")) is the map-free recipe on a weighted mixture with
# the masks' margin around the moving boxes, its own column in the report (weights and margin chosen on the
# tuning worlds, experiments/README.md):
#   uavexp-train -m +experiment=generalist train.leave_out=null algo=maskable_ppo_tuned train.timesteps=2400000
#     train.worlds.grid_city=5 train.worlds.dynamic=2 world.mask_margin_m=10 world.mask_margin_moving_only=true
#   python experiments/benchmark_retest.py sqlite:///outputs/benchmark/mlflow.db
#   uavexp-report experiment=benchmark out=experiments/results/benchmark
# The families are the benchmark's (experiments/benchmark.yaml's sweep, experiments/tuning.yaml's mixture).
defaults:
  - benchmark
  - override /setting: map_free
  - override /algo: ppo_protocol
  - override /world: urban5

world:
  observation: memory

train:
  worlds: {urban5: 1, urban10: 1, grid_city: 1, dense30: 1, dynamic: 1, windy: 1, gusty: 1, multi_cs: 1}

hydra:
  sweeper:
    params:  # the benchmark's sweep keys set to one value each, so that they do not multiply these runs
      setting: map_free
      world: urban5
      algo: ppo_protocol
      train.leave_out: null,urban5,urban10,grid_city,dense30,dynamic,windy,gusty,multi_cs
      seed: 0,1,2
