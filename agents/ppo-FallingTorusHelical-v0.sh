#!/usr/bin/env bash
# ppo-FallingTorusHelical-v0: rebuild the shipped policy from nothing.
# Generated from kkgym/pretrained/manifest.json by `python scripts/agent_recipes.py`; do not edit.
#
# Needs kkgym with the train extra: pip install "kkgym[train]", or a checkout's `make install`
# (then run it with .venv/bin on the PATH). RUN_DIR and OUT choose the run folder and where
# the rebuilt policy is published (a scratch folder: the shipped files are never replaced).
# Recorded: 1,007,616 environment steps in 62.5 s of training, 64 envs, seed 0 (run FallingTorusHelical-v0__ppo__0__20261213-043341),
# versions gymnasium 1.4.0, kkgym 0.1.0, numpy 2.4.6, python 3.11.7, stable_baselines3 2.9.2, torch 2.13.0+cpu.
# Shipped evaluation: success 100.0 % [98.1 %, 100.0 %] on 200 held-out episodes (reset seeds 10000...); target 90.0 %, met.
set -euo pipefail
run="${RUN_DIR:-runs/rebuild-ppo-FallingTorusHelical-v0}"
kkgym train --algo ppo --env FallingTorusHelical-v0 --seed 0 --run-dir "$run"
kkgym publish --out "${OUT:-runs/rebuilt}" "$run"
