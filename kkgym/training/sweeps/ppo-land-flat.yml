# A hyperparameter sweep of PPO on the land-flat task (kkgym sweep ppo-land-flat; in a checkout also
# python train.py --sweep kkgym/training/sweeps/ppo-land-flat.yml).
# Trials start from kkgym/training/hyperparams/ppo.yml's FallingTorus-v0 entry (64 envs x 64 steps) and
# train 300k steps each (a third of the baseline's budget, so that the settings that learn fast
# stand out); Optuna proposes the values below, and ASHA stops a trial at 100k steps (and 300k)
# when it is in the worse two thirds at that point, judged by the periodic evaluations (32 seeded
# episodes every 50k steps). The best trial's entry is written to runs/sweeps/ppo-land-flat/best.yml.
env: FallingTorus-v0
algo: ppo
hyperparams: ../hyperparams/ppo.yml
train:
  total_timesteps: 300000
  eval_freq: 50000
  eval_episodes: 32
  final_eval_episodes: 100
  checkpoint_freq: 50000
metric: success_rate
mode: max
num_samples: 16
search:
  learning_rate: {loguniform: [1.0e-4, 3.0e-3]}
  n_epochs: {randint: [3, 11]}
  batch_size: {choice: [512, 1024, 2048]}
  gamma: {choice: [0.98, 0.99, 0.995]}
  gae_lambda: {uniform: [0.9, 0.99]}
  clip_range: {uniform: [0.1, 0.3]}
  policy_kwargs.log_std_init: {uniform: [-2.0, 0.0]}
scheduler:
  type: asha
  grace_period: 100000
  reduction_factor: 3
