"""Pictures of falls: a trajectory in 3D with its horizontal projection, the tilt over time and the
classified regime; and regime maps over open-loop torque programs.

matplotlib is imported lazily (``pip install "kkgym[plots]"``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kkgym._optional import pyplot
from kkgym.envs.rendering import MAX_Z_STRETCH, corner_ticks
from kkgym.physics.params import TorusParams
from kkgym.physics.state import tilt_of

Array = NDArray[np.float64]


def _plt() -> Any:
    return pyplot("plots")


def plot_falls(
    falls: Sequence[tuple[str, Array]], dt: float, D: float, path: str | Path | None = None,
    classify: bool = True, title: str | None = None, regimes: Sequence[str | None] | None = None,
    success_tilt_deg: float | None = None,
) -> Any:
    """Draw one or more falls side by side: each a 3D path with its shadow on the bottom (the
    horizontal projection) and its end marked, and underneath, the tilt over time.

    ``falls`` is a list of (label, states (M, 13) sampled every dt seconds); D (m) sets the scale.
    The regime in each title is ``regimes[k]`` when given (an episode's ``info["regime"]``, the
    verdict the task scores), else with ``classify`` the classifier's on the recorded path. With
    ``success_tilt_deg`` the tilt panels show the land-flat task's success line. The 3D axes are
    to scale (x, y and z alike, see MAX_Z_STRETCH). Returns the matplotlib figure (and writes it
    to ``path`` when given).
    """
    plt = _plt()
    n = len(falls)
    fig = plt.figure(figsize=(4.2 * n, 8.0))
    # The 3D panels get the larger row, and room below for their x and y labels.
    grid = fig.add_gridspec(2, n, height_ratios=(1.45, 1.0), hspace=0.25, left=0.07, right=0.97,
                            bottom=0.07, top=0.9, wspace=0.3)
    for k, (label, states) in enumerate(falls):
        s = np.asarray(states, dtype=np.float64)
        x, y, z = s[:, 10], s[:, 11], s[:, 12]
        regime = regimes[k] if regimes is not None else None
        if regime is None and classify:
            from kkgym.envs.regime_info import classify_path

            regime = classify_path(s, dt, D).value
        ax = fig.add_subplot(grid[0, k], projection="3d")
        ax.plot(x, y, z, color="tab:blue", lw=1.2, label="path of the centre")
        ax.plot(x, y, np.zeros_like(z), color="0.55", lw=0.8, label="its projection on the bottom")
        ax.scatter([x[0]], [y[0]], [z[0]], color="tab:green", s=14, label="release")
        ax.scatter([x[-1]], [y[-1]], [z[-1]], color="tab:orange", s=14, label="end of the episode")
        half = max(0.5 * max(np.ptp(x), np.ptp(y)), 3.0 * D)
        cx, cy = 0.5 * (x.max() + x.min()), 0.5 * (y.max() + y.min())
        top = max(float(z.max()), 1e-3)
        ax.set_xlim(cx - half, cx + half)
        ax.set_ylim(cy - half, cy + half)
        ax.set_zlim(0.0, top)
        stretch = top / (2.0 * half)
        ax.set_box_aspect((1.0, 1.0, min(stretch, MAX_Z_STRETCH)))
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel("y (m)", fontsize=8)
        squeeze = stretch / MAX_Z_STRETCH
        ax.set_zlabel("z (m)" if squeeze <= 1.0 else f"z (m, drawn {squeeze:.1f}x shorter)",
                      fontsize=8)
        # x's largest and y's smallest tick meet at the front corner: neither is labelled.
        ax.set_xticks(corner_ticks(cx - half, cx + half, drop="upper"))
        ax.set_yticks(corner_ticks(cy - half, cy + half, drop="lower"))
        ax.zaxis.set_major_locator(plt.MaxNLocator(4))
        ax.tick_params(labelsize=7, pad=0)
        ax.set_title(f"{label}\nregime: {regime}" if regime else label, fontsize=10)
        if k == 0:
            ax.legend(loc="upper left", fontsize=7, frameon=False, bbox_to_anchor=(-0.05, 1.02))
        ax2 = fig.add_subplot(grid[1, k])
        t = dt * np.arange(len(s))
        ax2.plot(t, np.degrees(np.asarray(tilt_of(s[:, 6:10]))), color="tab:red", label="tilt")
        if success_tilt_deg is not None:
            ax2.axhline(success_tilt_deg, color="tab:green", ls="--", lw=1.0,
                        label=f"success: tilt ≤ {success_tilt_deg:g}° at contact")
            ax2.legend(loc="upper right", fontsize=7)
        ax2.set_xlabel("time (s)")
        ax2.set_ylabel("tilt (deg)")
        ax2.set_ylim(0.0, 90.0)
        ax2.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=100)
    return fig


def open_loop_fall(
    params: TorusParams, torque: Callable[[float, Array], Sequence[float]] | None, duration: float,
    height: float = 100.0, dt: float = 0.025, substeps: int = 3, tilt: float = 0.0,
) -> Array:
    """States (M, 13) every dt seconds of a fall from rest under an open-loop torque program."""
    from kkgym.physics.simulate import record
    from kkgym.physics.state import make_state, quat_from_tilt

    y0 = make_state(quat=quat_from_tilt(tilt), position=(0.0, 0.0, height))
    _, ys, _ = record(params, y0, duration, dt / substeps, substeps, torque=torque, land=True)
    return ys


TorqueProgram = Callable[[float, Array], tuple[float, float, float]]


def sinusoidal_torque(amplitude: float, frequency: float) -> TorqueProgram:
    """Torque (N m) amplitude sin(2 pi f t) about body axis 1."""
    return lambda t, y: (amplitude * math.sin(2.0 * math.pi * frequency * t), 0.0, 0.0)


def rotating_torque(amplitude: float, frequency: float) -> TorqueProgram:
    """Torque (N m) of constant size rotating in the body plane at f (Hz)."""
    w = 2.0 * math.pi * frequency
    return lambda t, y: (amplitude * math.cos(w * t), amplitude * math.sin(w * t), 0.0)


def regime_map(
    params: TorusParams, amplitudes: Sequence[float], frequencies: Sequence[float],
    program: Callable[[float, float], Callable[[float, Array], Any]], duration: float,
    path: str | Path | None = None, title: str = "", dt: float = 0.025,
) -> tuple[Any, list[list[str]]]:
    """Classify the fall under ``program(amplitude, frequency)`` on a grid and draw the map.

    Amplitudes are fractions of T_g; returns (figure, regimes[i_amplitude][i_frequency])."""
    from kkgym.envs.regime_info import classify_path
    from kkgym.regimes import Regime

    plt = _plt()
    names = [r.value for r in Regime]
    grid: list[list[str]] = []
    for a in amplitudes:
        row = []
        for f in frequencies:
            ys = open_loop_fall(params, program(a * params.T_g, f), duration, dt=dt)
            row.append(classify_path(ys, dt, params.D).value)
        grid.append(row)
    codes = np.array([[names.index(c) for c in row] for row in grid])
    fig, ax = plt.subplots(figsize=(1.0 + 0.8 * len(frequencies), 1.0 + 0.6 * len(amplitudes)))
    cmap = plt.get_cmap("tab10", len(names))
    ax.imshow(codes, cmap=cmap, vmin=-0.5, vmax=len(names) - 0.5, origin="lower", aspect="auto")
    for i, row in enumerate(grid):
        for j, c in enumerate(row):
            ax.text(j, i, c, ha="center", va="center", fontsize=7, color="white")
    ax.set_xticks(range(len(frequencies)), [f"{f:g}" for f in frequencies])
    ax.set_yticks(range(len(amplitudes)), [f"{a:g}" for a in amplitudes])
    ax.set_xlabel("torque frequency (Hz)")
    ax.set_ylabel("torque amplitude (fraction of T_g)")
    ax.set_title(title or f"regimes of a {duration:g} s fall")
    fig.tight_layout()
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
    return fig, grid
