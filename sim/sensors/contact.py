"""Contact sheets (the six camera views and a BEV in one picture) and the standard scene they
show (the one of bench/sim_step.py); `drivecot-render` (sim.render_cli) writes them.
"""

from __future__ import annotations

import cv2
import numpy as np

from sim.sensors.raster import CameraImage

LAYOUT = (("CAM_FRONT_LEFT", "CAM_FRONT", "CAM_FRONT_RIGHT"),
          ("CAM_BACK_LEFT", "CAM_BACK", "CAM_BACK_RIGHT"))


def contact_sheet(images: dict[str, CameraImage], bev: np.ndarray | None = None) -> np.ndarray:
    """RGB (rows, cols, 3) uint8: the six views in two rows (front, back) as nuScenes shows
    them, labelled, with the BEV (RGB) scaled to the sheet height on the right."""
    rows = []
    for ids in LAYOUT:
        tiles = []
        for cid in ids:
            img = images[cid].rgb.copy()
            cv2.putText(img, cid, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2,
                        cv2.LINE_AA)
            tiles.append(img)
        rows.append(np.concatenate(tiles, 1))
    sheet = np.concatenate(rows, 0)
    if bev is not None:
        h = sheet.shape[0]
        b = cv2.resize(bev, (int(bev.shape[1] * h / bev.shape[0]), h),
                       interpolation=cv2.INTER_AREA)
        sheet = np.concatenate([sheet, b], 1)
    return sheet


