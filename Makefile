# The README's two commands are `make train` and `make test`; both install what they need first.
# TORCH selects the torch build: the default pins the CPU wheel these machines carry; for CUDA use
# e.g. `make train TORCH=torch` (see docs/environment.md, "CPU or CUDA torch").
PYTHON ?= python3
VENV ?= .venv
TORCH ?= torch==2.13.0
PY := $(VENV)/bin/python
STAMP := $(VENV)/.kkgym-installed

.PHONY: install train test bench lint docs clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check "$(TORCH)" -e ".[train,render,dev,scale]"
	@touch $(STAMP)

install: $(STAMP)

train: $(STAMP)
	$(PY) train.py

test: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadfile

# The two benchmarks that print ratios against a baseline run in the same process (so the shared
# machine's load falls on both): env_speed.py a-e (single env vs Pendulum, 1024 envs vs CartPole's
# vector env, the integrator vs solve_ivp, SB3 PPO vs Pendulum, scaling in N and substeps) and
# kernel_speed.py (the physics kernel vs a numpy RK4). 75 s on 2 cores with a warm compile cache
# (env_speed 66 s, kernel_speed 8 s, measured 24 December 2026; a cold cache adds about a minute
# of compiling). The commands are here rather than in a benchmarks/run_all.py so that
# `make -n bench` shows them and each script keeps its own options;
# the others (cold_start, compare_refs, pingpong, instructions, soak, rllib_throughput,
# regime_confusion) answer narrower questions, take long or need a base ref, and are run by hand.
# Results go to BENCH_OUT, not over the committed benchmarks/results (BENCH_OUT=benchmarks/results
# to update those).
BENCH_OUT ?= runs/bench
bench: $(STAMP)
	$(PY) benchmarks/env_speed.py --out $(BENCH_OUT)
	$(PY) benchmarks/kernel_speed.py --out $(BENCH_OUT)/kernel_speed.json

lint: $(STAMP)
	$(PY) -m ruff check kkgym tests train.py benchmarks scripts
	$(PY) -m mypy kkgym

# Every file in docs/img, redrawn by the commands that the pages showing them name
# (tests/test_docs.py checks that each file there is named here). 5.4 minutes (200 s of CPU) on
# the shared 2 cores, load ~3, compiling included:
#   fall.png                                  the README's fall, zero and pd (10 s)
#   regime_map_sinusoidal.png, regime_map_rotating.png
#                                             60 open-loop falls of 40 s (1 min), docs/regimes.md
#   kirchhoff_regime_map.png, kirchhoff_falls.png, kirchhoff_regimes.json
#                                             600 Kirchhoff falls of 150 s (40 s), docs/physics.md §10.6
#   landflat.gif, zigzag.gif, helical.gif, chaotic.gif
#                                             one held-out episode (reset seed 10000) of a
#                                             controller that meets each id's task, as the README
#                                             says (20-90 s each)
IMG := docs/img
docs: $(STAMP)
	$(PY) scripts/plot_fall.py --env FallingTorus-v0 --controllers zero pd --seed 3 --out $(IMG)/fall.png
	$(PY) scripts/regime_map.py --out $(IMG)
	$(PY) scripts/kirchhoff_regimes.py --out $(IMG)
	$(PY) -m kkgym watch FallingTorus-v0 --policy pretrained --seed 10000 --speed 2 --width 400 --gif $(IMG)/landflat.gif
	$(PY) -m kkgym watch FallingTorusZigzag-v0 --policy zigzag_tilt --seed 10000 --speed 8 --width 400 --gif $(IMG)/zigzag.gif
	$(PY) -m kkgym watch FallingTorusHelical-v0 --policy pretrained --seed 10000 --speed 8 --width 400 --gif $(IMG)/helical.gif
	$(PY) -m kkgym watch FallingTorusChaotic-v0 --policy chaotifying_tilt --seed 10000 --speed 8 --width 400 --gif $(IMG)/chaotic.gif

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
