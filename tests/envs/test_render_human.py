"""render_mode="human" where nothing can be shown raises an error that names the fix (issue 16)."""

from __future__ import annotations

import os
import subprocess
import sys

import gymnasium as gym
import pytest

import kkgym  # noqa: F401

pytest.importorskip("matplotlib")
pytestmark = pytest.mark.skipif(sys.platform in ("darwin", "win32"),
                                reason="$DISPLAY and $WAYLAND_DISPLAY are the X11/Wayland test")


def test_no_display_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = gym.make("FallingTorus-v0", render_mode="human")
    with pytest.raises(RuntimeError, match=r'render_mode="human" needs a display.*\$DISPLAY.*'
                                           r'render_mode="rgb_array".*RecordVideo.*xvfb-run'):
        env.reset(seed=0)
    env.close()
    # rgb_array still renders without a display
    env = gym.make("FallingTorus-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.ndim == 3
    env.close()


def test_off_screen_backend_is_a_clear_error() -> None:
    """A display variable is set but matplotlib can only draw off-screen (MPLBACKEND=agg): the
    error names the backend and how to get an interactive one. In a child process, so that the
    backend choice does not leak into other tests."""
    code = ("import gymnasium as gym, kkgym\n"
            "env = gym.make('FallingTorus-v0', render_mode='human')\n"
            "try:\n    env.reset(seed=0)\nexcept RuntimeError as e:\n    print(e)\n")
    env = {**os.environ, "DISPLAY": ":987", "MPLBACKEND": "agg"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True).stdout
    assert "needs an interactive matplotlib backend" in out and "'agg'" in out
    assert "python3-tk" in out and 'render_mode="rgb_array"' in out
