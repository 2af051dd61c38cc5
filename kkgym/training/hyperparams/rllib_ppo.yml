# RLlib PPO on kkgym (python -m kkgym.training.rllib). Keyed by env id, like the zoo files beside it; each
# section is passed to the PPOConfig method of the same name (env_runners, training), `model` to
# rl_module(model_config=DefaultModelConfig(...)). The values copy ppo.yml's SB3 settings where
# RLlib has the same knob:
# - 2 env runners x 32 envs, fragments of 64 steps: the same 4096 steps per update as 64 x 64.
# - minibatches of 1024, 5 epochs, lr 1e-3, gamma 0.99, lambda 0.95, clip 0.2, max grad norm 0.5,
#   value loss weight 0.5 (SB3's vf_coef), no entropy bonus.
# - no KL penalty (SB3's PPO has none) and no value-loss clipping (RLlib's default clips the value
#   loss at 10, SB3 does not clip it).
# - two 64-unit tanh layers, separate value network, a state-independent log std (SB3's).
# - observations normalised by RLlib's MeanStdFilter connector (VecNormalize's norm_obs). RLlib
#   has no reward normalisation; the land-flat returns are of order 10, so none is needed.
FallingTorus-v0:
  n_timesteps: !!float 1e6
  normalize_obs: true
  env_runners:
    num_env_runners: 2
    num_envs_per_env_runner: 32
    rollout_fragment_length: auto
  training:
    train_batch_size_per_learner: 4096
    minibatch_size: 1024
    num_epochs: 5
    lr: !!float 1e-3
    gamma: 0.99
    lambda_: 0.95
    clip_param: 0.2
    vf_clip_param: !!float 1e9
    vf_loss_coeff: 0.5
    entropy_coeff: 0.0
    use_kl_loss: false
    grad_clip: 0.5
  model:
    fcnet_hiddens: [64, 64]
    fcnet_activation: tanh
    vf_share_layers: false
    free_log_std: true
