FallingTorus-v0:
  n_envs: 64
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 64
  batch_size: 1024
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 1e-3
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"

# Regime tasks: ~800-1200-step episodes (a 10 m fall at 20 Hz), rewarded densely for lateral motion
# of the right shape and by +10 at the end when the classifier names the task's regime. Longer
# rollouts and horizon than land-flat; the same small network.
FallingTorusHelical-v0: &regime
  n_envs: 64
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 128
  batch_size: 2048
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: !!float 5e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"

# Zigzag: the same, for 2M steps. The periodic evaluations (32 episodes) were zigzag in 0 % up to
# 1M steps, while PPO grew the swing; the policy at 2M steps is zigzag in 100 % of 200 held-out
# episodes.
FallingTorusZigzag-v0:
  <<: *regime
  n_timesteps: !!float 2e6

FallingTorusChaotic-v0: *regime
