#!/usr/bin/env bash
# ppo-FallingTorusChaotic-v0: rebuild the shipped policy from nothing.
# Generated from kkgym/pretrained/manifest.json by `python scripts/agent_recipes.py`; do not edit.
#
# Needs kkgym with the train extra: pip install "kkgym[train]", or a checkout's `make install`
# (then run it with .venv/bin on the PATH). RUN_DIR and OUT choose the run folder and where
# the rebuilt policy is published (a scratch folder: the shipped files are never replaced).
# Recorded: 2,399,232 environment steps in 483.3 s of training, 64 envs, seed 1 (run FallingTorusChaotic-v0__ppo__1__20261217-012532),
# versions gymnasium 1.4.0, kkgym 0.1.0, numpy 2.4.6, python 3.11.7, stable_baselines3 2.9.2, torch 2.13.0+cpu.
# Shipped evaluation: success 0.0 % [0.0 %, 1.9 %] on 200 held-out episodes (reset seeds 10000...); target 90.0 %, NOT met.
# Published: the run's best periodic evaluation (periodic evaluation success rate, then mean reward), not its last model.
set -euo pipefail
run="${RUN_DIR:-runs/rebuild-ppo-FallingTorusChaotic-v0}"
kkgym train --algo ppo --env FallingTorusChaotic-v0 --seed 1 --eval-freq 50000 --run-dir "$run"
kkgym publish --best --out "${OUT:-runs/rebuilt}" "$run"
