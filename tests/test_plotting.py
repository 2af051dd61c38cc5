"""Fall plots (kkgym.plotting.plot_falls): a legend for the path, its projection and the markers,
the land-flat success line, and 3D axes to scale."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from kkgym.plotting import MAX_Z_STRETCH, plot_falls


def _fall(height: float, drift: float, m: int = 50) -> np.ndarray:
    s = np.zeros((m, 13))
    s[:, 6] = 1.0  # identity quaternion: level
    s[:, 10] = np.linspace(0.0, drift, m)
    s[:, 12] = np.linspace(height, 0.0, m)
    return s


def test_legend_success_line_and_equal_axes() -> None:
    D = 0.05
    fig = plot_falls([("a", _fall(0.5, 0.4)), ("b", _fall(10.0, 0.2))], dt=0.025, D=D,
                     classify=False, regimes=["zigzag", None], success_tilt_deg=5.0)
    ax3d = [a for a in fig.axes if a.name == "3d"]
    ax2d = [a for a in fig.axes if a.name != "3d"]
    labels = [t.get_text() for t in ax3d[0].get_legend().get_texts()]
    assert labels == ["path of the centre", "its projection on the bottom", "release",
                      "end of the episode"]
    assert "regime: zigzag" in ax3d[0].get_title() and "regime" not in ax3d[1].get_title()
    for ax in ax2d:
        assert any(abs(line.get_ydata()[0] - 5.0) < 1e-12 for line in ax.get_lines()[1:])
    # to scale: box aspect z/x equals the data's z/x extent, unless more than MAX_Z_STRETCH
    for ax, (h, w) in zip(ax3d, [(0.5, max(0.4, 6 * D)), (10.0, max(0.2, 6 * D))], strict=True):
        bx, _, bz = ax.get_box_aspect()
        assert bz / bx == pytest.approx(min(h / w, MAX_Z_STRETCH), rel=1e-6)
    assert "shorter" in ax3d[1].get_zlabel() and "shorter" not in ax3d[0].get_zlabel()
