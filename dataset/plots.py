"""Small PNG charts drawn with OpenCV (no matplotlib): grouped bar charts with a title, axis
labels, y ticks, a legend and value labels, and a grid that tiles several charts into one image.

Images are BGR uint8 arrays (H, W, 3), as cv2.imwrite wants them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

FONT = cv2.FONT_HERSHEY_SIMPLEX
BLACK, GREY, LIGHT = (0, 0, 0), (110, 110, 110), (225, 225, 225)
PALETTE = ((180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148),
           (75, 86, 140))
"""Series colours (BGR), matplotlib's first tab colours."""
BAR_PX = 18  # width of one bar
TICKS = 5  # y ticks above zero


def _size(text: str, scale: float) -> tuple[int, int]:
    """Width and height (descenders included) of `text` in px."""
    (w, h), base = cv2.getTextSize(text, FONT, scale, 1)
    return w, h + base


def _put(img: np.ndarray, text: str, x: int, y: int, scale: float, color=BLACK) -> None:
    """Text with its top-left corner at (x, y) px."""
    (_, h), _ = cv2.getTextSize(text, FONT, scale, 1)
    cv2.putText(img, text, (x, y + h), FONT, scale, color, 1, cv2.LINE_AA)


def _put_vertical(img: np.ndarray, text: str, x: int, y: int, scale: float, color=BLACK) -> None:
    """Text reading bottom to top with its top-left corner at (x, y) px (clipped to img)."""
    w, h = _size(text, scale)
    strip = np.full((h, w, 3), 255, np.uint8)
    _put(strip, text, 0, 0, scale, color)
    strip = np.ascontiguousarray(np.rot90(strip))  # (w, h): first letter at the bottom
    y0, x0 = max(y, 0), max(x, 0)
    y1, x1 = min(y + w, img.shape[0]), min(x + h, img.shape[1])
    if y1 > y0 and x1 > x0:
        region = img[y0:y1, x0:x1]
        patch = strip[y0 - y:y1 - y, x0 - x:x1 - x]
        np.minimum(region, patch, out=region)  # dark text over whatever is behind it


def _ticks(v: float) -> tuple[float, int]:
    """(step, count) of y ticks above zero covering v: the step 1, 2, 2.5 or 5 times a power of
    ten, at most `TICKS` steps (1 step of 1 for v <= 0)."""
    if v <= 0:
        return 1.0, 1
    p = 10.0 ** math.floor(math.log10(v / TICKS))
    step = next(m * p for m in (1.0, 2.0, 2.5, 5.0, 10.0) if m * p * TICKS >= v - 1e-12)
    return step, math.ceil(v / step - 1e-9)


def _fmt(v: float) -> str:
    return f"{v:.0f}" if v >= 10 or v == int(v) else f"{v:.1f}"


def bar_chart(title: str, categories: Sequence[str], series: Mapping[str, Sequence[float]],
              ylabel: str, xlabel: str = "", height: int = 360) -> np.ndarray:
    """Grouped bars: one group per category, one bar per series (legend top right), the value
    above each bar, category names under the groups (vertical when they do not fit)."""
    names = list(series)
    values = np.array([list(series[n]) for n in names], float).reshape(len(names),
                                                                     len(categories))
    step, ticks = _ticks(float(values.max(initial=0.0)) * 1.1)
    top = step * ticks
    group = BAR_PX * max(len(names), 1) + 12
    label_w = max((_size(c, 0.4)[0] for c in categories), default=0)
    vertical = label_w > group - 4
    bottom = (label_w if vertical else _size("Xg", 0.4)[1]) + 14 + (22 if xlabel else 0)
    left, right, head = 64, 16, 52
    legend_w = sum(_size(n, 0.4)[0] + 28 for n in names)
    width = max(left + right + group * len(categories), legend_w + left + right,
                _size(title, 0.55)[0] + 2 * left)
    img = np.full((head + height + bottom, width, 3), 255, np.uint8)
    x0, y0, y1 = left, head, head + height  # plot area: x from x0, y from y0 (top) to y1 (zero)

    def ypx(v: float) -> int:
        return round(y1 - v / top * height)

    _put(img, title, (width - _size(title, 0.55)[0]) // 2, 6, 0.55)
    for k in range(ticks + 1):
        v = step * k
        cv2.line(img, (x0, ypx(v)), (width - right, ypx(v)), LIGHT, 1)
        label = _fmt(v)
        _put(img, label, x0 - 6 - _size(label, 0.4)[0], ypx(v) - 6, 0.4, GREY)
    _put_vertical(img, ylabel, 4, y0 + (height - _size(ylabel, 0.45)[0]) // 2, 0.45)
    lx = width - right - legend_w
    for s, n in enumerate(names):
        cv2.rectangle(img, (lx, 32), (lx + 12, 44), PALETTE[s % len(PALETTE)], -1)
        _put(img, n, lx + 16, 31, 0.4)
        lx += _size(n, 0.4)[0] + 28
    for c, cat in enumerate(categories):
        gx = x0 + c * group + 6
        for s in range(len(names)):
            v = float(values[s, c])
            bx = gx + s * BAR_PX
            cv2.rectangle(img, (bx, ypx(v)), (bx + BAR_PX - 3, y1), PALETTE[s % len(PALETTE)], -1)
            text = _fmt(v)
            tw, th = _size(text, 0.3)
            if tw <= BAR_PX:
                _put(img, text, bx + (BAR_PX - 3 - tw) // 2, ypx(v) - th - 1, 0.3)
            else:
                _put_vertical(img, text, bx + (BAR_PX - 3 - th) // 2, ypx(v) - tw - 2, 0.3)
        cw, ch = _size(cat, 0.4)
        if vertical:
            _put_vertical(img, cat, gx + (group - 12 - ch) // 2, y1 + 6, 0.4)
        else:
            _put(img, cat, gx + (group - 12 - cw) // 2, y1 + 6, 0.4)
    cv2.line(img, (x0, y0), (x0, y1), BLACK, 1)
    cv2.line(img, (x0, y1), (width - right, y1), BLACK, 1)
    if xlabel:
        _put(img, xlabel, x0 + (width - x0 - _size(xlabel, 0.45)[0]) // 2,
             img.shape[0] - 22, 0.45)
    return img


def grid(panels: Sequence[np.ndarray], cols: int) -> np.ndarray:
    """Tile the panels row by row, `cols` a row: each row as high as its highest panel, each
    column as wide as its widest."""
    rows = math.ceil(len(panels) / cols)
    hs = [max(p.shape[0] for p in panels[r * cols:(r + 1) * cols]) for r in range(rows)]
    ws = [max(p.shape[1] for p in panels[c::cols]) for c in range(min(cols, len(panels)))]
    ys, xs = np.cumsum([0, *hs]), np.cumsum([0, *ws])
    out = np.full((ys[-1], xs[-1], 3), 255, np.uint8)
    for k, p in enumerate(panels):
        r, c = divmod(k, cols)
        out[ys[r]:ys[r] + p.shape[0], xs[c]:xs[c] + p.shape[1]] = p
    return out


def save_png(path: Path, img: np.ndarray) -> None:
    """Write `img` as a PNG, creating the folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"could not write {path}")


__all__ = ["bar_chart", "grid", "save_png"]
