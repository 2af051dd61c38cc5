"""Write the recipe of every shipped policy into ``agents/``: ``agents/<name>.sh``, the commands that
rebuild it from nothing, with the record of the run that made it (steps, wall time, seed, its
held-out evaluation), all read from ``kkgym/pretrained/manifest.json``.

    python scripts/agent_recipes.py            # rewrite agents/*.sh
    python scripts/agent_recipes.py --check    # exit 1 if a recipe is missing, stale or extra

The commands are the model cards' (:func:`kkgym.pretrained.train_command` and
:func:`kkgym.pretrained.publish_command`), with a run folder of the recipe's own and the policy
published into a scratch folder (``runs/rebuilt`` by default), so that a rebuild never replaces
the shipped files and its evaluation can be read beside the shipped one.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import kkgym.pretrained

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ROOT / "agents"


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def record_lines(entry: Mapping[str, Any]) -> list[str]:
    """What the manifest recorded of the run and of its held-out evaluation, as comment lines."""
    ev = entry.get("eval") or {}
    lo, hi = ev.get("success_ci95", (float("nan"), float("nan")))
    out = [f"# Recorded: {int(entry['training_steps']):,} environment steps in "
           f"{float(entry['wall_time_s']):.1f} s of training, {entry['n_envs']} envs, seed "
           f"{entry['seed']} (run {entry['run']}),",
           f"# versions {', '.join(f'{k} {v}' for k, v in sorted((entry.get('versions') or {}).items()))}.",
           f"# Shipped evaluation: success {_pct(ev['success_rate'])} [{_pct(lo)}, {_pct(hi)}] on "
           f"{ev['episodes']} held-out episodes (reset seeds {ev['seed']}...); target "
           f"{_pct(entry['target_success'])}, {'met' if entry.get('meets_target') else 'NOT met'}."]
    if entry.get("selected"):
        sel = entry["selected"]
        out.append(f"# Published: the run's best periodic evaluation ({sel['by']}), not its last model.")
    return out


def recipe(entry: Mapping[str, Any]) -> str:
    """The text of ``agents/<name>.sh`` for one manifest entry."""
    name = entry["name"]
    train = kkgym.pretrained.train_command(entry)
    publish = kkgym.pretrained.publish_command(entry)
    head, _, _ = publish.rpartition(" ")  # "kkgym publish [--best]" without the recorded folder
    return "\n".join([
        "#!/usr/bin/env bash",
        f"# {name}: rebuild the shipped policy from nothing.",
        "# Generated from kkgym/pretrained/manifest.json by `python scripts/agent_recipes.py`; do not edit.",
        "#",
        '# Needs kkgym with the train extra: pip install "kkgym[train]", or a checkout\'s `make install`',
        "# (then run it with .venv/bin on the PATH). RUN_DIR and OUT choose the run folder and where",
        "# the rebuilt policy is published (a scratch folder: the shipped files are never replaced).",
        *record_lines(entry),
        "set -euo pipefail",
        f'run="${{RUN_DIR:-runs/rebuild-{name}}}"',
        f'{train} --run-dir "$run"',
        f'{head} --out "${{OUT:-runs/rebuilt}}" "$run"',
        "",
    ])


def commands(text: str) -> list[list[str]]:
    """The command lines of a recipe (not comments, ``set`` or assignments), split as the shell
    would (variables left as written)."""
    out = []
    for line in text.splitlines():
        s = line.strip()
        if not s or s.startswith("#") or s.startswith("set ") or s.startswith("run="):
            continue
        out.append(shlex.split(s))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python scripts/agent_recipes.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if a recipe is missing, stale or extra")
    ap.add_argument("--dir", type=Path, default=AGENTS, help="the folder of the recipes")
    a = ap.parse_args(argv)
    entries = kkgym.pretrained.manifest()["policies"]
    want = {f"{e['name']}.sh": recipe(e) for e in entries}
    bad = []
    for fname, text in want.items():
        path = a.dir / fname
        if a.check:
            if not path.is_file() or path.read_text() != text:
                bad.append(f"out of date: {path}")
        else:
            path.write_text(text)
            path.chmod(0o755)
            print(f"wrote {path}")
    extra = sorted(p.name for p in a.dir.glob("*.sh") if p.name not in want)
    bad += [f"not a shipped policy: {a.dir / n}" for n in extra]
    for line in bad:
        print(line, file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
