"""The ``kkgym`` command (also ``python -m kkgym``): list the ids and policies, watch or record a
policy, evaluate, show a model card, locate or clear the compile cache, export the shipped
policies for the RL Zoo.

    kkgym list
    kkgym watch FallingTorus-v0                                  # the pretrained PPO, on screen
    kkgym watch FallingTorus-v0 --policy pd --gif fall.gif       # record instead (GIF and/or MP4)
    kkgym watch FallingTorusZigzag-v0 --policy zigzag_tilt --video zigzag.mp4 --speed 4
    kkgym evaluate FallingTorus-v0 --policy zero pd pretrained --episodes 100
    kkgym card FallingTorus-v0 --algo sac
    kkgym cache [--clear]
    kkgym zoo-export rl-trained-agents                         # then: python -m rl_zoo3.enjoy -f ...
    kkgym train --algo sac --total-timesteps 200000            # a training run (kkgym train --help)
    kkgym sweep ppo-land-flat --num-samples 16                 # a Ray Tune sweep (the scale extra)
    kkgym publish --out my-policies runs/<run>                 # a finished run as a shipped policy

A policy (``--policy``) is ``pretrained`` (the shipped policy of ``--algo``, default ppo), a
heuristic by name with optional arguments (``zero``, ``random``, ``pd``, ``pd:kp=5,kd=2``,
``zigzag_tilt``, ...: ``kkgym list`` names them), or a saved stable-baselines3 model, ``PATH.zip``
(algorithm ``--algo``, else the one the file names) or ``ALGO:PATH``. ``kkgym evaluate``
resets episode k with seed 10000 + k by default: the held-out seeds of the shipped policies' tables
and model cards (training resets use 0, 1, ...). Watching, recording and evaluating need the ``render``
and, for trained policies, the ``train`` extra.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: Output frame rate of recordings, frames per second, unless --fps says otherwise.
DEFAULT_FPS = 10.0
#: Width in pixels of recorded frames, unless --width says otherwise (GIFs stay small).
DEFAULT_WIDTH = 480


# ----- policies ----------------------------------------------------------------------------------
def resolve_policy(spec: str, env_id: str, algo: str | None = None, seed: int = 0
                   ) -> tuple[str, Any]:
    """(label, controller) for a ``--policy`` spec (see the module docstring); ``algo`` is that of
    ``pretrained`` (default ppo) and of a ``PATH.zip`` (default: the one the file names).
    ValueError for an unknown ``env_id`` or spec."""
    from kkgym.control.env_ids import check_env_id
    from kkgym.control.evaluate import make_controller
    from kkgym.control.models import Algo, SB3Controller

    check_env_id(env_id)

    if spec == "pretrained":
        import kkgym.pretrained

        return f"{algo or 'ppo'} (pretrained)", kkgym.pretrained.load(env_id, algo or "ppo")
    head = spec.partition(":")[0]
    if spec.endswith(".zip") and head.lower() not in {a.value for a in Algo}:
        ctrl = SB3Controller.load(algo, spec)  # algo None: the archive's own
        return f"{ctrl.name.partition(':')[0]}:{Path(spec).stem}", ctrl
    return spec, make_controller(spec, env_id, seed)


# ----- running and recording episodes ------------------------------------------------------------
@dataclass
class EpisodeRecord:
    """One watched episode: what happened, and the frames kept (RGB, (H, W, 3) uint8 each)."""

    seed: int
    steps: int = 0
    episode_return: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)
    frames: list[np.ndarray] = field(default_factory=list)

    def summary(self, task: str) -> str:
        """One line: length, return, landing, regime, and the success of ``task`` (the env's
        ``config.task`` value): ``info["is_success"]`` where the env gives it, else the classifier
        naming the task's regime for a regime task and ``info["success"]`` for the others."""
        i = self.info
        parts = [f"seed {self.seed}: {self.steps} steps, return {self.episode_return:.2f}"]
        if i.get("landed"):
            parts.append(f"landed after {i['fall_time']:.2f} s at {i['tilt_at_landing_deg']:.1f}° tilt, "
                         f"{i['landing_speed']:.3f} m/s")
        else:
            parts.append(f"did not land (t = {i.get('time', 0.0):.1f} s)")
        if "regime" in i:
            parts.append(f"regime {i['regime']}")
        if "is_success" in i:
            ok = bool(i["is_success"])
        else:
            from kkgym.envs.tasks import get_task

            regime = get_task(task).regime
            ok = i.get("regime") == regime if regime else bool(i.get("success", False))
        parts.append("success" if ok else "no success")
        return "; ".join(parts)


def run_episode(env: Any, controller: Any, seed: int, every: int = 0,
                max_steps: int | None = None) -> EpisodeRecord:
    """Run one episode of ``controller`` on ``env`` (reset with ``seed``); with ``every`` > 0 keep
    ``env.render()`` of the first step and of every ``every``-th step after it, and of the last."""
    rec = EpisodeRecord(seed=seed)
    obs, _ = env.reset(seed=seed)
    state = None
    start = np.ones(1, dtype=bool)
    if every:
        rec.frames.append(env.render())
    while True:
        action, state = controller.predict(obs, state=state, episode_start=start,
                                           deterministic=True)
        start = np.zeros(1, dtype=bool)
        obs, reward, term, trunc, info = env.step(np.asarray(action, dtype=np.float32).reshape(3))
        rec.steps += 1
        rec.episode_return += float(reward)
        done = bool(term or trunc) or (max_steps is not None and rec.steps >= max_steps)
        if every and (rec.steps % every == 0 or done):
            rec.frames.append(env.render())
        if done:
            rec.info = dict(info)
            return rec


def _resize(frame: np.ndarray, width: int) -> Any:
    from PIL import Image

    img = Image.fromarray(frame)
    if width and img.width != width:
        img = img.resize((width, round(img.height * width / img.width)), Image.Resampling.LANCZOS)
    return img


def write_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float = DEFAULT_FPS,
              width: int = DEFAULT_WIDTH, colors: int = 64) -> Path:
    """Frames to an animated GIF, resized to ``width`` px with one adaptive palette of ``colors``
    (the first frame's, so unchanged pixels stay unchanged and the GIF stays small); loops."""
    from PIL import Image

    if not frames:
        raise ValueError("no frames to write")
    imgs = [_resize(f, width) for f in frames]
    palette = imgs[len(imgs) // 2].quantize(colors=colors, method=Image.Quantize.MEDIANCUT)
    quant = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in imgs]
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    quant[0].save(out, save_all=True, append_images=quant[1:], duration=round(1000.0 / fps),
                  loop=0, optimize=True, disposal=1)
    return out


def write_video(frames: Sequence[np.ndarray], path: str | Path, fps: float = DEFAULT_FPS,
                width: int = 0) -> Path:
    """Frames to a video (MP4/H.264 by the suffix) with moviepy (the ``render`` extra)."""
    try:
        try:
            from moviepy import ImageSequenceClip
        except ImportError:  # moviepy 1.x
            from moviepy.editor import ImageSequenceClip
    except ImportError as err:
        raise ImportError('writing a video needs moviepy: pip install "kkgym[render]"') from err
    if not frames:
        raise ValueError("no frames to write")
    arrs = [np.asarray(_resize(f, width)) if width else f for f in frames]
    # H.264 wants even sizes
    h, w = (arrs[0].shape[0] // 2) * 2, (arrs[0].shape[1] // 2) * 2
    clip = ImageSequenceClip([a[:h, :w] for a in arrs], fps=fps)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    clip.write_videofile(str(out), codec="libx264", audio=False, logger=None)
    return out


def frame_stride(render_fps: float, speed: float, fps: float) -> int:
    """Steps between kept frames so that ``fps`` frames play ``speed`` times real time."""
    for name, v in (("speed", speed), ("fps", fps)):
        if not v > 0:
            raise ValueError(f"{name} must be > 0, got {v!r}")
    return max(1, round(render_fps * speed / fps))


# ----- commands ----------------------------------------------------------------------------------
def cmd_list(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import kkgym
    from kkgym.envs.tasks import task_for_env

    print("environment ids:")
    for env_id, (kwargs, steps) in kkgym.ENV_IDS.items():
        spec = gym.spec(env_id)
        task = task_for_env(env_id).name
        print(f"  {env_id:26s} task {task:9s} control step {kwargs.get('control_dt', 0.025):g} s, "
              f"at most {steps} steps{' (vector entry point: native)' if spec.vector_entry_point else ''}")
    print("pretrained policies (kkgym watch ID --policy pretrained --algo ALGO):")
    try:
        import kkgym.pretrained

        for p in kkgym.pretrained.list():
            lo, hi = p.success_ci95
            print(f"  {p.env_id:26s} {p.algo:4s} success {100 * p.success_rate:5.1f} % "
                  f"[{100 * lo:.1f}, {100 * hi:.1f}] on {p.episodes} held-out episodes")
    except ValueError as err:
        print(f"  (none: {err})")
    print("heuristics (--policy NAME or NAME:key=value,...), with the tasks they are for:")
    for h, tasks in heuristic_tasks().items():
        print(f"  {h:18s} {', '.join(tasks) if tasks else '(none of the shipped tasks)'}")
    return 0


def heuristic_tasks() -> dict[str, list[str]]:
    """Each heuristic's name -> the tasks it is meant for (the tasks that list it; each task's
    heuristics are also the rows beside its trained policies in docs/baselines.md's tables)."""
    from kkgym.control.heuristics import Heuristic
    from kkgym.envs.tasks import Task

    out: dict[str, list[str]] = {h.value: [] for h in Heuristic}
    for task in Task:
        for spec in task.heuristics:
            out.setdefault(spec.partition(":")[0], []).append(task.name)
    return out


def cmd_watch(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import kkgym  # noqa: F401  (registers the ids)

    record = bool(args.video or args.gif)
    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    if args.max_steps is not None and args.max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {args.max_steps}")
    label, ctrl = resolve_policy(args.policy, args.env_id, args.algo, args.seed)
    env = gym.make(args.env_id, render_mode="rgb_array" if record else "human")
    every = frame_stride(env.metadata["render_fps"], args.speed, args.fps) if record else 0
    print(f"{args.env_id}, policy {label}" + (f", a frame every {every} steps" if record else ""),
          file=sys.stderr)
    task = env.unwrapped.config.task.value  # type: ignore[attr-defined]
    frames: list[np.ndarray] = []
    try:
        for k in range(args.episodes):
            rec = run_episode(env, ctrl, args.seed + k, every, args.max_steps)
            frames += rec.frames
            print(rec.summary(task))
    finally:
        env.close()
    if args.gif:
        out = write_gif(frames, args.gif, args.fps, args.width)
        print(f"wrote {out} ({len(frames)} frames, {out.stat().st_size / 1024:.0f} kB)", file=sys.stderr)
    if args.video:
        out = write_video(frames, args.video, args.fps)
        print(f"wrote {out} ({len(frames)} frames, {out.stat().st_size / 1024:.0f} kB)", file=sys.stderr)
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from kkgym.control.evaluate import evaluate_controllers

    ctrls = dict(resolve_policy(s, args.env_id, args.algo, args.seed) for s in args.policy)
    ev = evaluate_controllers(ctrls, args.env_id, args.episodes, args.seed, verbose=False)
    print(ev.markdown())
    if args.out:
        for path in ev.write(args.out):
            print(f"wrote {path}", file=sys.stderr)
    return 0


def cmd_card(args: argparse.Namespace) -> int:
    import kkgym.pretrained

    print(kkgym.pretrained.card(args.env_id, args.algo))
    return 0


def cmd_cache(args: argparse.Namespace) -> int:
    from kkgym import _jit

    if args.clear:
        folder = _jit.clear_cache()
        print(f"cleared {folder.parent if folder else 'nothing (caching is off)'}")
        return 0
    folder = _jit.cache_folder()
    if folder is None:
        print("caching is off (no writable folder; set KKGYM_CACHE_DIR)")
        return 0
    files = [p for p in folder.rglob("*") if p.is_file()]
    size = sum(p.stat().st_size for p in files)
    print(folder)
    print(f"{sum(p.suffix == '.nbc' for p in files)} compiled entries, {size / 1e6:.1f} MB; "
          f"other versions beside it: {len(list(folder.parent.glob('numba-*'))) - 1}",
          file=sys.stderr)
    return 0


def cmd_zoo_export(args: argparse.Namespace) -> int:
    from kkgym.zoo import export_pretrained

    for path in export_pretrained(args.folder, env_ids=args.env):
        print(path)
    print(f"\nenjoy one with: python -m rl_zoo3.enjoy --algo ppo --env FallingTorus-v0 "
          f"--gym-packages kkgym -f {args.folder} --no-render -n 1000", file=sys.stderr)
    return 0


def cmd_train(argv: Sequence[str]) -> int:
    from kkgym.training.command import train

    return train(argv, prog="kkgym train")


def cmd_sweep(argv: Sequence[str]) -> int:
    from kkgym.training.sweep import cli

    return cli(argv, prog="kkgym sweep")


def cmd_publish(argv: Sequence[str]) -> int:
    from kkgym.training.publish import main

    return main(argv, prog="kkgym publish")


#: The training commands (kkgym.training; the train extra, and scale for Ray): their options are
#: their trainers' dataclasses, parsed by their own parsers, so :func:`main` hands them the rest
#: of the command line (their subparsers below only list them in ``kkgym --help``).
TRAINING_COMMANDS = {
    "train": (cmd_train, "train a policy (stable-baselines3, or --backend rllib), then table it"),
    "sweep": (cmd_sweep, "a hyperparameter or seed sweep of training runs on Ray Tune"),
    "publish": (cmd_publish, "a finished run as a policy with its manifest entry and model card"),
}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="kkgym", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sub.add_parser("list", help="the environment ids, pretrained policies and heuristics (with "
                   "their tasks)").set_defaults(run=cmd_list)

    def policy_args(p: argparse.ArgumentParser, many: bool, seed: int, seed_help: str) -> None:
        p.add_argument("env_id", help="a registered id, e.g. FallingTorus-v0, or MODULE:ID for an "
                                      "id that importing MODULE registers")
        p.add_argument("--policy", nargs="+" if many else None,
                       default=["pretrained"] if many else "pretrained",
                       help="pretrained, a heuristic (zero, pd, pd:kp=5, ...), PATH.zip or ALGO:PATH")
        p.add_argument("--algo", default=None,
                       help="algorithm of 'pretrained' (default ppo) and of PATH.zip (default: "
                            "the one the file names)")
        p.add_argument("--seed", type=int, default=seed, help=seed_help)

    from kkgym._cli_help import HelpFormatter

    w = sub.add_parser("watch", help="show a policy's episodes, or record them (--gif, --video)",
                       formatter_class=HelpFormatter)
    policy_args(w, many=False, seed=0, seed_help="reset seed (episode k: seed + k)")
    w.add_argument("--episodes", type=int, default=1, help="episodes to show or record")
    w.add_argument("--gif", default=None, metavar="OUT.gif", help="record to an animated GIF")
    w.add_argument("--video", default=None, metavar="OUT.mp4", help="record to a video (moviepy)")
    w.add_argument("--fps", type=float, default=DEFAULT_FPS, help="frames per second of a recording")
    w.add_argument("--speed", type=float, default=1.0, help="playback speed of a recording (x real time)")
    w.add_argument("--width", type=int, default=DEFAULT_WIDTH, help="GIF width in pixels")
    w.add_argument("--max-steps", type=int, default=None, help="stop an episode after this many steps")
    w.set_defaults(run=cmd_watch)

    e = sub.add_parser("evaluate", help="evaluate policies on the same seeded episodes",
                       formatter_class=HelpFormatter)
    # HELD_OUT_SEED, not imported: kkgym.control.evaluate imports numba, and --help should be quick
    policy_args(e, many=True, seed=10_000,
                seed_help="episode k is reset with seed + k (held-out seeds by default, as in "
                          "the shipped policies' tables and model cards; training uses 0, 1, ...)")
    e.add_argument("--episodes", type=int, default=100, help="episodes per policy")
    e.add_argument("--out", default=None, help="folder for evaluation.{md,json,csv}")
    e.set_defaults(run=cmd_evaluate)

    c = sub.add_parser("card", help="print a pretrained policy's model card")
    c.add_argument("env_id")
    c.add_argument("--algo", default="ppo")
    c.set_defaults(run=cmd_card)

    k = sub.add_parser("cache", help="print the compile cache's folder (or --clear it)")
    k.add_argument("--clear", action="store_true", help="delete every cached entry")
    k.set_defaults(run=cmd_cache)

    z = sub.add_parser("zoo-export", help="write the shipped policies in the RL Zoo's folder layout")
    z.add_argument("folder", help="the Zoo's log folder (-f of rl_zoo3.enjoy)")
    z.add_argument("--env", nargs="+", default=None, help="only these ids (default: all)")
    z.set_defaults(run=cmd_zoo_export)

    for name, (_, text) in TRAINING_COMMANDS.items():
        sub.add_parser(name, help=f"{text} (kkgym {name} --help)", add_help=False)
    return ap


#: Exit status when the reader of the output went away (``kkgym list | head -3``): 128 + SIGPIPE,
#: what the shell reports for a program that SIGPIPE ends.
EXIT_BROKEN_PIPE = 141


def main(argv: Sequence[str] | None = None) -> int:
    rest = list(sys.argv[1:] if argv is None else argv)
    if rest and rest[0] in TRAINING_COMMANDS:
        return TRAINING_COMMANDS[rest[0]][0](rest[1:])
    args = build_parser().parse_args(argv)
    try:
        code = int(args.run(args))
        sys.stdout.flush()  # here, where a closed pipe can be caught, not at interpreter exit
        return code
    except BrokenPipeError:
        # Python's recipe (the signal module's docs): point stdout at devnull so that the flush at
        # exit does not fail again, and exit quietly.
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except (ValueError, ImportError, RuntimeError) as err:
        print(f"kkgym {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
