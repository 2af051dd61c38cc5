# A search for PPO settings that land flat within 1e5 environment steps (issue 31's target), from
# ppo.yml's FallingTorus-v0 entry (kkgym sweep ppo-land-flat-1e5). At 64 envs x 64 steps the
# baseline makes only 24 updates in 1e5 steps, so the search is over what buys more learning per
# step: shorter rollouts (more updates), more epochs, larger steps and the initial exploration.
# Each trial trains 1e5 steps, evaluated on 32 seeded episodes every 25k; ASHA stops the worse two
# thirds at 50k. The best trial's entry goes to runs/sweeps/ppo-land-flat-1e5/best.yml.
env: FallingTorus-v0
algo: ppo
hyperparams: ../hyperparams/ppo.yml
train:
  total_timesteps: 100000
  eval_freq: 25000
  eval_episodes: 32
  final_eval_episodes: 100
  checkpoint_freq: 50000
metric: success_rate
mode: max
num_samples: 16
search:
  n_steps: {choice: [8, 16, 32, 64]}
  batch_size: {choice: [256, 512, 1024]}
  n_epochs: {randint: [5, 21]}
  learning_rate: {loguniform: [3.0e-4, 1.0e-2]}
  gamma: {choice: [0.98, 0.99]}
  policy_kwargs.log_std_init: {uniform: [-2.0, 0.0]}
scheduler:
  type: asha
  grace_period: 50000
  reduction_factor: 3
