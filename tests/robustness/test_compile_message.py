"""The first compile of a process says so, once, on the ``kkgym`` logger (issue 16): what, how
long, where the cache is, and that a part not used before compiles later (issue 29: it had
promised "once per version"); a process that loads everything from the cache says nothing."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# Two compiled functions (clearance inlines others): still one message.
CODE = """
import logging, sys
import numpy as np
{setup}
from kkgym import _jit
from kkgym.physics import kernel
from kkgym.physics.params import TorusParams
y = np.zeros(13); y[6] = 1.0; y[12] = 1.0
p = TorusParams().pack()
kernel.clearance(y, p)
kernel.clearance(y, p)
print(_jit.cache_folder())
"""


def _run(cache: Path, setup: str = "") -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("KKGYM_CACHE_DIR", "NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(KKGYM_CACHE_DIR=str(cache), NUMBA_CACHE_DIR=str(cache / "numba-default"),
               PYTHONPATH=str(ROOT), PYTHONDONTWRITEBYTECODE="1")
    p = subprocess.run([sys.executable, "-c", CODE.format(setup=setup)], env=env,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return p


def test_first_compile_is_announced_once_then_never(tmp_path: Path) -> None:
    cold = _run(tmp_path)
    folder = cold.stdout.split()[-1]
    lines = [line for line in cold.stderr.splitlines() if "kkgym: compiling" in line]
    assert len(lines) == 1, cold.stderr
    line = lines[0]
    assert folder in line and "kkgym cache" in line
    # what it compiles first: a compiled function of the package, by its qualified name
    assert re.search(r"starting with kkgym\.[\w.]+", line), line
    # how long, as docs/robustness.md section 7 measured it
    assert "14-19 s for one env, 24-36 s for a vector env of 1024, on 2 cores" in line, line
    # and no promise that it is the last: parts not used before compile later, saying so again
    assert "once per version" not in line
    assert "compile only the parts not used before" in line and "with this message again" in line
    warm = _run(tmp_path)
    assert warm.stdout.split()[-1] == folder
    assert "compiling" not in warm.stderr, warm.stderr


def test_the_message_can_be_silenced(tmp_path: Path) -> None:
    quiet = _run(tmp_path, setup='logging.getLogger("kkgym").setLevel(logging.ERROR)')
    assert "compiling" not in quiet.stderr, quiet.stderr
