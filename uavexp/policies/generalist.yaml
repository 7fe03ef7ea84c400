seed: 0
world:
  size_m: 1000.0
  h_min_m: 0.0
  h_max_m: 160.0
  n_obstacles: 5
  obstacle_size_min_m: 20.0
  obstacle_size_max_m: 150.0
  obstacle_height_min_m: 20.0
  obstacle_height_max_m: 160.0
  goal_radius_m: 10.0
  speed_mps: 10.0
  dt_s: 1.0
  n_rays: 16
  r_fov_m: 100.0
  max_steps: null
  observation: memory
  near_field_m: 30.0
  memory_steps: 32
  mask_margin_m: 10.0
  mask_margin_moving_only: true
  layout: random
  block_size_m: 100.0
  street_min_m: 30.0
  street_max_m: 60.0
  tall_share: 0.0
  moving_share: 0.0
  obstacle_speed_min_mps: 1.0
  obstacle_speed_max_mps: 5.0
  wind_speed_min_mps: 0.0
  wind_speed_max_mps: 0.0
  wind_gust_std_mps: 0.0
  wind_gust_time_s: 5.0
  n_charging_stations: 1
energy:
  battery_preset: paper
  capacity_mah: 4000.0
  voltage_v: null
  p0_w: 79.86
  pi_w: 88.63
  u_tip_mps: 120.0
  v0_mps: 4.03
  d0: 0.6
  rho_kgpm3: 1.225
  solidity: 0.05
  rotor_area_m2: 0.503
  climb_power: false
  weight_n: 20.0
  charge_power_w: null
reward:
  terms:
    progress: 0.1
    success: 100.0
    collision: 100.0
    empty_battery: 100.0
    charge: 50.0
  progress_gamma: 1.0
  goal_distance: euclidean
selector:
  delta: 0.5
  metric: reach
  latch: true
  margin: 0.0
  wind_aware: false
algo:
  name: maskable_ppo
  policy: MlpPolicy
  kwargs:
    n_steps: 128
    batch_size: 1024
    n_epochs: 8
    learning_rate: 0.0003838523837767037
    gamma: 0.995
    gae_lambda: 0.95
    ent_coef: 0.003847778162483129
    clip_range: 0.3
    policy_kwargs:
      net_arch:
      - 128
      - 128
train:
  timesteps: 2400000
  n_envs: 64
  obstacles: null
  worlds:
    urban5: 1.0
    urban10: 1.0
    grid_city: 5.0
    dense30: 1.0
    dynamic: 2.0
    windy: 1.0
    gusty: 1.0
    multi_cs: 1.0
  leave_out: null
  eval_freq: 50000
  eval_episodes: 200
  checkpoint_freq: 50000
  torch_threads: 1
  progress_bar: true
  log_every: 50000
  warm_start: none
  warm_start_steps: 65536
  warm_start_epochs: 30
  warm_start_critic_steps: 0
  warm_start_keep_steps: 0
eval:
  obstacles:
  - 5
  episodes: 1000
  seed: 8000000
  deterministic: true
  batch_size: 500
  trajectories: 4
  spl: false
tracking:
  uri: sqlite:///outputs/generalist_mm/mlflow.db
  experiment: benchmark
  run_name: null
  log_model: true
  parent_run: null
  description: 'The benchmark beyond the paper, in the map-free and the map-aware
    setting: PPO, A2C, DQN, MaskablePPO and RecurrentPPO with their tuned values (and
    PPO with the recipe''s) trained on each world family (urban5, urban10, grid_city,
    dense30, dynamic, windy, gusty, multi_cs) with 3 seeds and the same 600k-step
    budget, the heuristic and the oracle beside them, each tested once on 1000 worlds
    of its family from seeds 8,000,000+.'
  outage_limit_s: 300.0
render:
  episodes: 2
resources:
  cpus_per_job: 1
  torch_threads: null
  mem_gb: 4
  timeout_min: 120
model: null
run: null
policy: null
resume: null
