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


def _overlaps(fig: object, ax: object) -> list[tuple[str, str]]:
    """Pairs of tick labels of a 3D axes whose drawn boxes intersect (after the figure is drawn)."""
    fig.canvas.draw()  # type: ignore[attr-defined]
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    labels = []
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):  # type: ignore[attr-defined]
        # The ticks as drawn (get_ticklabels() would lay them out again, in 2D): those whose
        # location the locator gives inside the view.
        lo, hi = sorted(axis.get_view_interval())
        locs = {float(v) for v in axis.get_majorticklocs() if lo <= v <= hi}
        labels += [t.label1 for t in axis.majorTicks
                   if t.get_loc() in locs and t.label1.get_visible() and t.label1.get_text()]
    boxes = [(t.get_text(), t.get_window_extent(renderer)) for t in labels]
    return [(a, b) for i, (a, ba) in enumerate(boxes) for b, bb in boxes[i + 1:] if ba.overlaps(bb)]


@pytest.mark.parametrize(("height", "drift"), [(1.0, 0.0), (1.0, 0.02), (1.0, 0.4), (10.0, 0.3), (10.0, 3.0)])
def test_tick_labels_do_not_overlap(height: float, drift: float) -> None:
    """Neither a fall plot's 3D panel nor a video frame's path panel draws one tick label over
    another (x's last and y's first meet at the front corner), at the sizes they are drawn."""
    from kkgym.envs.rendering import TorusRenderer
    from kkgym.physics import TorusParams

    s = _fall(height, drift)
    s[:, 11] = np.linspace(0.0, 0.5 * drift, len(s))
    fig = plot_falls([("a", s), ("b", s)], dt=0.025, D=0.05, classify=False)
    ax = next(a for a in fig.axes if a.name == "3d")
    assert _overlaps(fig, ax) == []
    assert len(ax.get_xticks()) >= 2 and len(ax.get_yticks()) >= 2
    r = TorusRenderer()
    r.draw(s, TorusParams(), release_height=height)
    assert _overlaps(r.fig, r.ax) == []
    assert len(r.ax.get_xticks()) >= 2 and len(r.ax.get_yticks()) >= 2
    r.close()
