"""The ``kkgym`` command (kkgym.cli; ``python -m kkgym``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from kkgym import cli


def test_list_names_every_id_policy_and_heuristic(capsys: pytest.CaptureFixture[str]) -> None:
    import kkgym
    from kkgym.control.heuristics import Heuristic

    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    for env_id in kkgym.ENV_IDS:
        assert env_id in out
    for h in Heuristic:
        assert h.value in out
    assert "pretrained policies" in out


def test_python_dash_m_kkgym_runs_the_cli() -> None:
    out = subprocess.run([sys.executable, "-m", "kkgym", "--help"], capture_output=True, text=True,
                         check=False)
    assert out.returncode == 0 and "watch" in out.stdout and "evaluate" in out.stdout
    out = subprocess.run([sys.executable, "-m", "kkgym"], capture_output=True, text=True, check=False)
    assert out.returncode == 2 and "COMMAND" in out.stderr  # argparse: a command is required


def test_watch_records_a_gif_at_the_asked_speed(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                                ) -> None:
    from PIL import Image

    gif = tmp_path / "fall.gif"
    # render_fps is 40 (control step 0.025 s): speed 2 at 10 fps keeps every 8th step.
    assert cli.main(["watch", "FallingTorus-v0", "--policy", "zero", "--gif", str(gif),
                     "--max-steps", "40", "--speed", "2", "--fps", "10", "--width", "200"]) == 0
    out = capsys.readouterr()
    assert "seed 0: 40 steps" in out.out and "did not land" in out.out
    im = Image.open(gif)
    assert im.format == "GIF" and im.size[0] == 200
    assert im.n_frames == 1 + 40 // 8  # the first frame, then every 8th step (the 40th is the last)
    assert im.info["duration"] == 100


def test_watch_records_a_video(tmp_path: Path) -> None:
    pytest.importorskip("moviepy")
    mp4 = tmp_path / "fall.mp4"
    assert cli.main(["watch", "FallingTorus-v0", "--policy", "pd", "--video", str(mp4),
                     "--max-steps", "24", "--speed", "1"]) == 0
    assert mp4.stat().st_size > 1000
    assert mp4.read_bytes()[4:8] == b"ftyp"  # an MP4 container


def test_watch_pretrained_lands(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    assert cli.main(["watch", "FallingTorus-v0", "--policy", "pretrained", "--seed", "10000",
                     "--gif", str(tmp_path / "p.gif"), "--speed", "8"]) == 0
    out = capsys.readouterr().out
    assert "landed after" in out and "; success" in out


def test_evaluate_compares_policies_on_the_same_episodes(capsys: pytest.CaptureFixture[str],
                                                        tmp_path: Path) -> None:
    assert cli.main(["evaluate", "FallingTorus-v0", "--policy", "zero", "pd", "--episodes", "6",
                     "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "zero" in out and "pd" in out and "|" in out
    assert (tmp_path / "evaluation.json").is_file()


def test_cache_prints_the_folder(capsys: pytest.CaptureFixture[str]) -> None:
    from kkgym import _jit

    assert cli.main(["cache"]) == 0
    folder = _jit.cache_folder()
    assert capsys.readouterr().out.strip() == (str(folder) if folder else
                                               "caching is off (no writable folder; set KKGYM_CACHE_DIR)")


def test_card_prints_the_model_card(capsys: pytest.CaptureFixture[str]) -> None:
    import kkgym.pretrained

    assert cli.main(["card", "FallingTorus-v0", "--algo", "sac"]) == 0
    assert capsys.readouterr().out.strip() == kkgym.pretrained.card("FallingTorus-v0", "sac").strip()


@pytest.mark.parametrize(("argv", "message"), [
    (["watch", "FallingTorus-v0", "--policy", "nosuch", "--gif", "x.gif"], "nosuch"),
    (["watch", "FallingTorus-v0", "--policy", "zero", "--gif", "x.gif", "--speed", "0"], "speed must be > 0"),
    (["watch", "FallingTorus-v0", "--policy", "zero", "--gif", "x.gif", "--episodes", "0"],
     "--episodes must be >= 1"),
    (["card", "FallingTorusZigzag-v0", "--algo", "td3"], "no pretrained 'td3' policy"),
    (["watch", "NoSuchEnv-v0", "--policy", "zero", "--gif", "x.gif"], "NoSuchEnv-v0"),
])
def test_bad_arguments_are_one_clear_line(argv: list[str], message: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str],
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"kkgym {argv[0]}: error:") and message in err
    assert not (tmp_path / "x.gif").exists()


def test_watch_on_screen_without_a_display_says_how_to_record(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if sys.platform in ("darwin", "win32"):
        pytest.skip("the $DISPLAY test is for X11/Wayland systems")
    assert cli.main(["watch", "FallingTorus-v0", "--policy", "zero"]) == 2
    err = capsys.readouterr().err
    assert "needs a display" in err and "--gif" in err


def test_the_training_commands_are_listed_and_have_their_own_options(
        capsys: pytest.CaptureFixture[str]) -> None:
    out = subprocess.run([sys.executable, "-m", "kkgym", "--help"], capture_output=True, text=True,
                         check=False).stdout
    for name in ("train", "sweep", "publish"):
        assert name in out
    for argv, needle in ((["train", "--help"], "--total-timesteps"),
                         (["train", "--backend", "rllib", "--help"], "--num-env-runners"),
                         (["sweep", "--help"], "ppo-land-flat"),
                         (["publish", "--help"], "--out")):
        with pytest.raises(SystemExit) as exc:
            cli.main(argv)
        assert exc.value.code == 0 and needle in capsys.readouterr().out
    assert cli.main(["train", "--env", "NoSuchEnv-v0"]) == 2
    assert capsys.readouterr().err.startswith("kkgym train: error:")
