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

# Zigzag: the same, for 4M steps. At 2M steps seed 0 was zigzag in 100 % of 200 held-out
# episodes but seed 1 in 17 % (80 % helical: an elliptic swing whose plane turned with a spin of
# -0.7 rad/s); at 4M both pass (100 % and 99 %). Periodic evaluations of seed 1 still swing
# between 44 % and 100 % after 2.5M steps.
FallingTorusZigzag-v0:
  <<: *regime
  n_timesteps: !!float 4e6

# Chaotic: from scratch, on the spectral dense term (kkgym/envs/tasks/chaotic.py) and a regime bonus of
# 50, and the published policy is the run's best periodic evaluation (train.py keeps it as
# best_model.zip, by the classifier's success rate; kkgym.training.publish --best), not its last model:
# PPO finds deterministic chaotic policies on the way and loses them again (after 0.05-0.9M
# steps), whatever the settings tried (docs/baselines.md, "Chaotic"). Published: seed 1 (100 %
# of 200 held-out episodes); seed 0 gives 94 %, seed 2 83 %: not robust across seeds. Why these:
# - gamma 0.999, gae_lambda 0.98: the dense term reacts to a 10 s spectral window, and the bonus
#   comes at the end of a 1200-step episode.
# - use_sde (noise fixed per 128-step rollout, a function of the state): with plain Gaussian
#   action noise PPO learned to be chaotic *through its own noise* (training episodes 66 %
#   chaotic, the deterministic policy 0 %); gSDE's noise is a deterministic perturbation of the
#   feedback law within a rollout, so the chaos it is paid for is that of a deterministic law.
#   log_std_init -2.5: exp(-2.5) times the latent features' norm, an action noise of ~0.3.
# - learning_rate lin_5e-4: steps shrink as training goes on (the zoo's linear schedule).
FallingTorusChaotic-v0:
  <<: *regime
  n_timesteps: !!float 4e6
  gamma: 0.999
  gae_lambda: 0.98
  learning_rate: lin_5e-4
  use_sde: True
  sde_sample_freq: -1
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.5)"
