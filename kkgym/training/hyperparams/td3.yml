FallingTorus-v0:
  n_envs: 16
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  learning_starts: 10000
  buffer_size: 300000
  batch_size: 512
  learning_rate: !!float 1e-3
  gamma: 0.99
  tau: 0.02
  train_freq: 1
  gradient_steps: 4
  noise_type: 'normal'
  noise_std: 0.2
  policy_kwargs: "dict(net_arch=[64, 64])"
