# The main config: every group can be swapped on the command line, e.g. `reward=paper world=urban10`,
# and every value overridden, e.g. `train.timesteps=50000 eval.episodes=200`.
defaults:
  - base_config
  - world: urban5
  - energy: paper
  - reward: shaped_charge
  - selector: planner
  - setting: recipe
  - algo: ppo_tuned
  - train: default
  - eval: default
  - tracking: default
  - render: default
  - resources: default
  - _self_

seed: 0

hydra:
  run:
    dir: outputs/runs/${now:%Y-%m-%d}/${now:%H-%M-%S}-${hydra.job.name}
  sweep:
    dir: outputs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  callbacks:
    uavexp_sweep:
      _target_: uavexp.cli.SweepCallback
