"""Seeded episodes of every env id, single and vector, reduced to digests of their numbers.

``python tests/envs/seeded_figures.py [--root CHECKOUT] [--out FILE]`` runs the cases below on the
kkgym of CHECKOUT (default: this one) and writes ``tests/envs/data/seeded_figures.json``;
``tests/envs/test_seeded_figures.py`` runs them again and compares; ``--cases NAME ...`` re-records
only those cases in the file. The file was recorded from the code before the envs redesign (issue
13), so the comparison says the redesign changed no number; the regime-task cases whose verdicts
the sustained classification (issue 14) changed were re-recorded after it with ``--cases`` (their
``regime``, ``reward_regime``, ``success`` and the rewards of those episodes' last steps differ,
nothing else: run with the classifier before issue 14 they give the recorded numbers).

Every case steps an env with seeded actions through several episodes (autoresets included) with
domain randomization, observation noise and the disturbance on (or, for the compiled-draw path of
the vector env's autoreset, with a fixed torus). What is kept:

- ``checkpoints``: a chained digest of each step's observation, reward, terminated and truncated,
  read every ``EVERY`` steps (the first one that differs says where the numbers parted);
- ``keys``: per info key, a digest of its values over the whole case, whether every value was zero
  (False, "") and at how many steps it was present.

Numbers are compared by value, dtype and shape (-0.0 counts as 0.0); strings by their text.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
DATA = HERE / "data" / "seeded_figures.json"
EVERY = 25

IDS = ("FallingTorus-v0", "FallingTorusZigzag-v0", "FallingTorusHelical-v0", "FallingTorusChaotic-v0")
#: Domain randomization, noise and disturbance on.
FULL: dict[str, Any] = {"gamma_range": (1.1, 1.4), "eps_range": (0.15, 0.25), "D_range": (0.04, 0.06),
                        "obs_noise": 0.02, "disturbance": 0.2}
FIXED: dict[str, Any] = {"obs_noise": 0.02, "disturbance": 0.2}
#: Regime tasks released lower and cut at 20 s, so that a case sees several episodes.
SHORT_REGIME: dict[str, Any] = {"release_height": 2.0, "max_episode_time": 20.0}


def canonical(v: Any) -> bytes:
    """The bytes a value is compared by (dtype, shape, values; -0.0 as 0.0; text of strings)."""
    a = np.asarray(v)
    if a.dtype.kind in "OUS":
        return b"str" + str(a.shape).encode() + "\x1f".join(str(x) for x in a.ravel()).encode()
    if a.dtype.kind == "f":
        a = a + a.dtype.type(0.0)
    return a.dtype.str.encode() + str(a.shape).encode() + np.ascontiguousarray(a).tobytes()


def is_zero(v: Any) -> bool:
    a = np.asarray(v)
    if a.dtype.kind in "OUS":
        return all(str(x) == "" for x in a.ravel())
    return bool(np.all(a == 0))


class Recorder:
    def __init__(self) -> None:
        self.chain = hashlib.sha256()
        self.checkpoints: list[str] = []
        self.keys: dict[str, dict[str, Any]] = {}
        self._h: dict[str, Any] = {}
        self.t = 0

    def infos(self, infos: dict[str, Any]) -> None:
        for k in sorted(infos):
            h = self._h.setdefault(k, hashlib.sha256())
            h.update(self.t.to_bytes(8, "little") + canonical(infos[k]))
            rec = self.keys.setdefault(k, {"zero": True, "steps": 0})
            rec["zero"] = rec["zero"] and is_zero(infos[k])
            rec["steps"] += 1

    def step(self, obs: Any, reward: Any, term: Any, trunc: Any, infos: dict[str, Any]) -> None:
        for v in (obs, reward, term, trunc):
            self.chain.update(canonical(v))
        self.infos(infos)
        self.t += 1
        if self.t % EVERY == 0:
            self.checkpoints.append(self.chain.hexdigest()[:16])

    def result(self) -> dict[str, Any]:
        for k, h in self._h.items():
            self.keys[k]["digest"] = h.hexdigest()[:16]
        return {"steps": self.t, "final": self.chain.hexdigest()[:16],
                "checkpoints": self.checkpoints, "keys": self.keys}


def policy(obs: Any, rng: np.random.Generator, k: int) -> Any:
    """Seeded actions for a batch of observations (n, 13): rows of even index a noisy leveling
    feedback (so that some episodes land flat), odd ones uniform in [-1.2, 1.2] (clipping
    included) with a slow sinusoid on axis 1 every third step."""
    o = np.atleast_2d(np.asarray(obs, dtype=np.float64))
    n = o.shape[0]
    s = np.where(o[:, 8] >= 0.0, 1.0, -1.0)
    pd = np.stack([-10.0 * s * o[:, 7] - 10.0 * o[:, 3], 10.0 * s * o[:, 6] - 10.0 * o[:, 4],
                   -3.0 * o[:, 5]], axis=1)
    a = rng.uniform(-1.2, 1.2, (n, 3))
    if k % 3 == 0:
        a[:, 0] = np.sin(0.15 * k)
    lead = (np.arange(n) + k // 400) % 2 == 0
    a[lead] = 0.8 * pd[lead] + 0.5 * a[lead]
    return a.astype(np.float32)


def _kwargs(env_id: str, base: dict[str, Any]) -> dict[str, Any]:
    kw = dict(base)
    if env_id != "FallingTorus-v0":
        kw.update(SHORT_REGIME)
    return kw


def single_case(env_id: str, kw: dict[str, Any], steps: int, seed: int,
                options: dict[str, Any] | None = None) -> dict[str, Any]:
    import gymnasium as gym

    env = gym.make(env_id, **kw)
    rec = Recorder()
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed, options=options)
    rec.step(obs, 0.0, False, False, info)
    episode = 0
    for k in range(steps):
        obs, r, te, tr, info = env.step(policy(obs, rng, k + 400 * episode)[0])
        rec.step(obs, r, te, tr, info)
        if te or tr:
            episode += 1
            # Alternate seeded and unseeded resets, and options on some.
            opts = options if episode % 2 else None
            obs, info = env.reset(seed=seed + 100 * episode if episode % 3 else None, options=opts)
            rec.step(obs, 0.0, False, False, info)
    env.close()
    return rec.result()


def vector_case(env_id: str, kw: dict[str, Any], n: int, mode: str, steps: int, seed: int,
                parallel: bool | None = None) -> dict[str, Any]:
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode

    env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                       autoreset_mode=AutoresetMode(mode), parallel=parallel, **kw)
    rec = Recorder()
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    rec.step(obs, np.zeros(n), np.zeros(n, bool), np.zeros(n, bool), info)
    for k in range(steps):
        obs, r, te, tr, info = env.step(policy(obs, rng, k))
        rec.step(obs, r, te, tr, info)
        if k == steps // 2:  # a partial reset, half of the rows seeded anew
            mask = np.arange(n) % 2 == 0
            seeds = [seed + 1000 + i if mask[i] else None for i in range(n)]
            obs, info = env.reset(seed=seeds, options={"reset_mask": mask})
            rec.step(obs, np.zeros(n), np.zeros(n, bool), np.zeros(n, bool), info)
    env.close()
    return rec.result()


def cases() -> dict[str, Any]:
    """name -> (function, arguments) of every case."""
    out: dict[str, Any] = {}
    for env_id in IDS:
        out[f"single/{env_id}/full"] = (single_case, (env_id, _kwargs(env_id, FULL), 700, 3))
        out[f"single/{env_id}/fixed"] = (single_case, (env_id, _kwargs(env_id, FIXED), 500, 4))
        for n in (1, 8, 72):
            for mode in ("NextStep", "SameStep"):
                for name, base in (("full", FULL), ("fixed", FIXED)):
                    steps = 900 if n == 1 else (450 if n < 72 else 420)
                    out[f"vector/{env_id}/{n}/{mode}/{name}"] = (
                        vector_case, (env_id, _kwargs(env_id, base), n, mode, steps, 10 + n))
    # Reset options, a given torus included.
    out["single/FallingTorus-v0/options"] = (single_case, (
        "FallingTorus-v0", FULL, 400, 5,
        {"tilt_deg": 30.0, "azimuth_deg": 40.0, "omega": [0.1, -0.2, 1.0], "height": 0.8}))
    # A regime task at its registered settings, one whole 60 s episode and part of the next.
    out["single/FallingTorusZigzag-v0/registered"] = (
        single_case, ("FallingTorusZigzag-v0", {"disturbance": 0.05}, 1300, 6))
    # The threaded path forced on, and forced off.
    out["vector/FallingTorus-v0/72/NextStep/fixed/threads"] = (
        vector_case, ("FallingTorus-v0", FIXED, 72, "NextStep", 300, 7, True))
    out["vector/FallingTorus-v0/72/NextStep/fixed/serial"] = (
        vector_case, ("FallingTorus-v0", FIXED, 72, "NextStep", 300, 7, False))
    return out


def record(names: list[str] | None = None) -> dict[str, Any]:
    import kkgym  # noqa: F401 (registers the ids)

    res = {}
    for name, (fn, args) in cases().items():
        if names is None or name in names:
            res[name] = fn(*args)
    return res


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=Path, default=HERE.parents[1], help="checkout whose kkgym runs")
    ap.add_argument("--out", type=Path, default=DATA)
    ap.add_argument("--cases", nargs="+", metavar="NAME",
                    help="re-record only these cases, keeping the file's other entries as they are "
                         "(for a deliberate change of behaviour confined to some cases)")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(args.root))
    import kkgym

    print(f"kkgym from {Path(kkgym.__file__).parent}", file=sys.stderr)
    if args.cases:
        unknown = sorted(set(args.cases) - set(cases()))
        if unknown:
            ap.error(f"--cases: no case(s) {unknown}; the cases: {sorted(cases())}")
        res = json.loads(args.out.read_text())
        res.update(record(args.cases))
    else:
        res = record()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1, sort_keys=True) + "\n")
    print(f"{len(res)} cases -> {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
