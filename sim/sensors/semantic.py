"""Semantic classes of the camera (and LiDAR) labels: CARLA 0.9.14+ ids and palette."""

from __future__ import annotations

from enum import IntEnum

import numpy as np


class SemanticClass(IntEnum):
    """CARLA's semantic tags (0.9.14+, Cityscapes-like). VEHICLE is CARLA's "Car"."""

    NONE = 0
    ROAD = 1
    SIDEWALK = 2
    BUILDING = 3
    WALL = 4
    FENCE = 5
    POLE = 6
    TRAFFIC_LIGHT = 7
    TRAFFIC_SIGN = 8
    VEGETATION = 9
    TERRAIN = 10
    SKY = 11
    PEDESTRIAN = 12
    RIDER = 13
    VEHICLE = 14
    TRUCK = 15
    BUS = 16
    TRAIN = 17
    MOTORCYCLE = 18
    BICYCLE = 19
    STATIC = 20
    DYNAMIC = 21
    OTHER = 22
    WATER = 23
    ROADLINE = 24
    GROUND = 25


# RGB, indexed by class id (CARLA's CityScapesPalette)
PALETTE_RGB = np.array([
    (0, 0, 0), (128, 64, 128), (244, 35, 232), (70, 70, 70), (102, 102, 156), (190, 153, 153),
    (153, 153, 153), (250, 170, 30), (220, 220, 0), (107, 142, 35), (152, 251, 152),
    (70, 130, 180), (220, 20, 60), (255, 0, 0), (0, 0, 142), (0, 0, 70), (0, 60, 100),
    (0, 80, 100), (0, 0, 230), (119, 11, 32), (110, 190, 160), (170, 120, 50), (55, 90, 80),
    (45, 60, 150), (157, 234, 50), (81, 0, 81),
], np.uint8)


def colorize(semantic: np.ndarray) -> np.ndarray:
    """Class ids (H, W) uint8 -> RGB (H, W, 3) uint8 with CARLA's palette (unknown ids black)."""
    lut = np.zeros((256, 3), np.uint8)
    lut[: len(PALETTE_RGB)] = PALETTE_RGB
    return lut[semantic]
