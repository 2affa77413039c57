"""dataset.plots: bars as tall as their values, in the series colours; grids that tile."""

from __future__ import annotations

import numpy as np

from dataset.plots import PALETTE, bar_chart, grid


def bar_height(img: np.ndarray, color: tuple[int, int, int]) -> int:
    """Rows (px) holding the colour: the tallest bar of that series."""
    return int(np.all(img == color, axis=2).any(axis=1).sum())


def test_bars_scale_with_values_and_use_series_colours():
    img = bar_chart("t", ["a", "b"], {"one": [10, 40], "two": [20, 0]}, "y", "x")
    assert img.ndim == 3 and img.dtype == np.uint8
    one, two = bar_height(img, PALETTE[0]), bar_height(img, PALETTE[1])
    assert one > 0 and abs(one / two - 2.0) < 0.15  # tallest: 40 against 20


def test_long_labels_widen_nothing_but_the_bottom_margin():
    short = bar_chart("t", ["a", "b"], {"s": [1, 2]}, "y")
    long = bar_chart("t", ["a" * 30, "b"], {"s": [1, 2]}, "y")
    assert long.shape[1] == short.shape[1] and long.shape[0] > short.shape[0]


def test_grid_tiles_rows_and_columns():
    a, b = np.zeros((10, 20, 3), np.uint8), np.zeros((30, 5, 3), np.uint8)
    g = grid([a, b, a], 2)
    assert g.shape == (40, 25, 3)
    assert (g[:10, :20] == 0).all() and (g[10:30, 5:20] == 255).all()
