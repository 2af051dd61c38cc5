FallingTorus-v0:
  n_envs: 64
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 8
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 7e-4
  ent_coef: 0.0
  max_grad_norm: 0.5
  use_rms_prop: true
  normalize_advantage: false
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
