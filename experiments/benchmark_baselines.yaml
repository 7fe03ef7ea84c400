# @package _global_
# The benchmark's baselines: the heuristic and the oracle on every world family, tested on the benchmark's
# worlds (conf/experiment/benchmark.yaml); deterministic, so one run each, with its Wilson interval.
#   uavexp-eval -m +experiment=benchmark_baselines
defaults:
  - benchmark

hydra:
  sweeper:
    params:
      algo: ppo_tuned  # unused by the baselines: one value, so that the sweep does not repeat them
      seed: "0"
      policy: heuristic,oracle
