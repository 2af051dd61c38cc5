# A seed sweep: 5 training seeds of one configuration (python train.py --sweep
# kkgym/training/sweeps/ppo-land-flat-seeds.yml [--hyperparams runs/sweeps/ppo-land-flat/best.yml]), every one
# trained to the end (no search, no early stopping), reported as the mean final success rate over
# seeds with its Student-t 95 % interval. The default configuration is the baseline's: ppo.yml's
# FallingTorus-v0 entry at its full 1M steps.
env: FallingTorus-v0
algo: ppo
hyperparams: ../hyperparams/ppo.yml
seeds: 5
train:
  eval_freq: 100000
  eval_episodes: 32
  final_eval_episodes: 200
metric: success_rate
mode: max
