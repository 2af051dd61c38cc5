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

# Chaotic: the same 1M steps, but the published policy does not start from scratch: from scratch
# PPO games the dense term (helical loops, <= 14.5 % chaotic). It is trained with
#   train.py --env FallingTorusChaotic-v0 --init-from agents/pretrained/init/ppo-zigzag-variant.zip
# a policy that already makes chaotic paths (see docs/baselines.md, "Chaotic: fine-tuned"). Keep
# the 1M: fine-tuned to 3M steps it drifts back to helical loops (42.5 % chaotic).
FallingTorusChaotic-v0: *regime
