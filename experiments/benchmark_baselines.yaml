# @package _global_
# The benchmark's baselines: the heuristic and the oracle on every world family in both settings, tested on
# the benchmark's worlds (experiments/benchmark.yaml); deterministic, so one run each, with its Wilson
# interval. The heuristic's task flag comes from the setting's charge decision; the oracle reads the map in
# both and is the ceiling of each.
#   uavexp-eval -m +experiment=benchmark_baselines
defaults:
  - benchmark

hydra:
  sweeper:
    params:
      algo: ppo_tuned  # unused by the baselines: one value, so that the sweep does not repeat them
      seed: "0"
      policy: heuristic,oracle
