"""Off-screen (and on-screen) drawing of a falling torus with matplotlib.

Imported lazily by the env, so matplotlib is only needed when rendering
(``pip install "kkgym[render]"``).
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np
from numpy.typing import NDArray

from kkgym._optional import pyplot
from kkgym.physics.params import TorusParams
from kkgym.physics.state import rotation_matrix, tilt_of

#: A fall's 3D panel (the env's path panel and kkgym.plotting's fall plots alike) is drawn to scale
#: (equal x, y, z) unless its height is more than this many times its horizontal extent; then z is
#: compressed to that ratio and its label says by how much.
MAX_Z_STRETCH = 3.0

WIDTH, HEIGHT, DPI = 800, 420, 80
#: matplotlib backends that draw off-screen only: render_mode="human" would show nothing.
NON_INTERACTIVE = frozenset({"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"})
_FIX = ('use render_mode="rgb_array" and record the frames (gymnasium.wrappers.RecordVideo, or '
        '`kkgym watch ID --gif out.gif` / `--video out.mp4`; rl_zoo3.enjoy: --no-render), or run '
        'where a display is available (a desktop session, ssh -X, or xvfb-run)')


def require_display() -> None:
    """Raise RuntimeError naming the fix when render_mode="human" cannot show anything: on Linux
    and other X11/Wayland systems without $DISPLAY or $WAYLAND_DISPLAY, or wherever matplotlib
    can only draw off-screen (no GUI toolkit, or MPLBACKEND / an earlier choice set Agg)."""
    if sys.platform not in ("darwin", "win32") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise RuntimeError(f'render_mode="human" needs a display, and neither $DISPLAY nor '
                           f"$WAYLAND_DISPLAY is set: {_FIX}")
    import matplotlib.pyplot as plt

    backend = str(plt.get_backend()).lower()
    if backend in NON_INTERACTIVE:
        raise RuntimeError(f'render_mode="human" needs an interactive matplotlib backend, but '
                           f"matplotlib draws with {backend!r} (off-screen: no GUI toolkit found, or "
                           f"MPLBACKEND or an earlier matplotlib.use chose it): install one (e.g. "
                           f"`pip install pyqt6`, or the system's python3-tk), or {_FIX}")


def torus_surface(
    params: TorusParams, n_major: int = 36, n_minor: int = 12
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Body-frame surface grid of the torus (axis e3), each (n_major, n_minor), m."""
    u = np.linspace(0.0, 2.0 * math.pi, n_major)
    v = np.linspace(0.0, 2.0 * math.pi, n_minor)
    U, V = np.meshgrid(u, v, indexing="ij")
    rr = params.R + params.r * np.cos(V)
    return rr * np.cos(U), rr * np.sin(U), params.r * np.sin(V)


def corner_ticks(lo: float, hi: float, drop: str, n: int = 3) -> list[float]:
    """Two to ``n`` round tick values inside [lo, hi], at least a third of the range apart (a
    foreshortened 3D axis has room for little more), leaving out the fifth of the range at its
    ``drop`` end ("upper" or "lower"), where another axis's labels begin."""
    from matplotlib.ticker import MaxNLocator

    span = hi - lo
    kept: list[float] = []
    for bins in range(n, n + 4):  # finer steps until two ticks are left
        kept = []
        for v in MaxNLocator(bins).tick_values(lo, hi):
            inside = lo <= v <= hi and (v < hi - 0.2 * span if drop == "upper" else v > lo + 0.2 * span)
            if inside and (not kept or v - kept[-1] >= span / 3.0) and len(kept) < n:
                kept.append(float(v))
        if len(kept) >= 2:
            break
    return kept


class TorusRenderer:
    """Draws the torus in its orientation, its path so far, the bottom and a tilt readout."""

    def __init__(self, human: bool = False) -> None:
        self.human = human
        self._plt = pyplot("render", interactive=human)
        if human:
            require_display()
        if human:
            self._plt.ion()
        self.fig = self._plt.figure(figsize=(WIDTH / DPI, HEIGHT / DPI), dpi=DPI)
        # The two panels fill the frame (the default margins leave half of it blank), the path's a
        # little wider than the close-up, which needs no axes.
        grid = self.fig.add_gridspec(1, 2, width_ratios=(1.25, 1.0), left=0.0, right=1.0,
                                     bottom=0.1, top=0.9, wspace=0.0)
        self.ax = self.fig.add_subplot(grid[0], projection="3d")
        self.ax_close = self.fig.add_subplot(grid[1], projection="3d")

    def draw(self, path: NDArray[np.float64], params: TorusParams,
             release_height: float, time: float = 0.0) -> NDArray[np.uint8]:
        """Render the last state of ``path`` (M, 13) and the path; returns an RGB frame (H, W, 3)."""
        ax = self.ax
        ax.cla()
        y = path[-1]
        pos = y[10:13]
        R = rotation_matrix(y[6:10])
        xs, ys, zs = torus_surface(params)
        pts = np.stack([xs, ys, zs], axis=-1) @ R.T + pos
        ax.plot_surface(pts[..., 0], pts[..., 1], pts[..., 2], color="tab:orange",
                        linewidth=0, antialiased=False, shade=True)
        ax.plot(path[:, 10], path[:, 11], path[:, 12], color="tab:blue", lw=1.0)
        # A view box that follows the torus horizontally and shows the full fall height.
        half = max(4.0 * params.D, 0.5 * float(np.ptp(path[:, 10:12])) + 2.0 * params.D)
        cx, cy = float(pos[0]), float(pos[1])
        top = max(release_height, float(path[:, 12].max())) + params.D
        gx, gy = np.meshgrid([cx - half, cx + half], [cy - half, cy + half])
        ax.plot_surface(gx, gy, np.zeros_like(gx), color="tan", alpha=0.5)
        ax.set_xlim(cx - half, cx + half)
        ax.set_ylim(cy - half, cy + half)
        ax.set_zlim(0.0, top)
        # To scale (x, y, z alike) unless the fall is more than MAX_Z_STRETCH times as high as the
        # box is wide; then z is drawn shorter, and its label says by how much.
        stretch = top / (2.0 * half)
        ax.set_box_aspect((1.0, 1.0, min(MAX_Z_STRETCH, stretch)))
        # Few tick labels, large enough to read in a GIF at half width: the default ones (7-8 per
        # axis) overlap at this size. x's largest and y's smallest tick meet at the front corner
        # (the default view), so neither is labelled.
        ax.set_xticks(corner_ticks(cx - half, cx + half, drop="upper"))
        ax.set_yticks(corner_ticks(cy - half, cy + half, drop="lower"))
        ax.zaxis.set_major_locator(self._plt.MaxNLocator(4))
        ax.tick_params(labelsize=9, pad=0)
        ax.set_xlabel("x (m)", fontsize=10, labelpad=0)
        ax.set_ylabel("y (m)", fontsize=10, labelpad=0)
        squeeze = stretch / MAX_Z_STRETCH
        ax.set_zlabel("z (m)" if squeeze <= 1.0 else f"z (m), drawn {squeeze:.1f}x shorter",
                      fontsize=10, labelpad=8)
        tilt = math.degrees(float(tilt_of(y[6:10])))
        ax.set_title(f"t = {time:5.2f} s   height {pos[2]:.3f} m")
        # Close-up: the torus at the origin in its orientation, with the vertical for reference.
        cl = self.ax_close
        cl.cla()
        loc = np.stack([xs, ys, zs], axis=-1) @ R.T
        cl.plot_surface(loc[..., 0], loc[..., 1], loc[..., 2], color="tab:orange",
                        linewidth=0.2, edgecolor="0.3", antialiased=False, shade=True)
        e3 = R[:, 2] * params.D
        cl.plot([0, 0], [0, 0], [-params.D, params.D], color="0.4", ls="--", lw=1.0)
        cl.plot([0, e3[0]], [0, e3[1]], [0, e3[2]], color="tab:blue", lw=2.0)
        lim = 0.75 * params.D
        cl.set_xlim(-lim, lim)
        cl.set_ylim(-lim, lim)
        cl.set_zlim(-lim, lim)
        cl.set_box_aspect((1.0, 1.0, 1.0))
        cl.set_axis_off()
        cl.set_title(f"tilt {tilt:5.1f}°")
        self.fig.canvas.draw()
        frame = np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()
        if self.human:
            self._plt.pause(0.001)
        return frame

    def close(self) -> None:
        self._plt.close(self.fig)
