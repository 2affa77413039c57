import math

import numpy as np

from agent.metrics import (
    DECISION_NAMES,
    PATH_NAMES,
    aspect_accuracy,
    f1_per_class,
    first_waypoint_angle_deg,
    open_loop_table,
    path_accuracy,
)
from expert.cot import FinalDecision, PathClass


def test_f1_by_hand():
    gt = np.array([0, 0, 1, 1, 2])
    pred = np.array([0, 1, 1, 1, 0])
    f1 = f1_per_class(pred, gt, 4)
    # class 0: tp 1, 2 predicted, 2 true -> 2/4; class 1: tp 2, 3 pred, 2 true -> 4/5;
    # class 2: tp 0 -> 0; class 3: absent -> NaN
    assert np.allclose(f1[:3], [0.5, 0.8, 0.0]) and math.isnan(f1[3])


def _wp(angle_deg: float) -> np.ndarray:
    a = math.radians(angle_deg)
    return np.array([[5 * math.cos(a), 5 * math.sin(a)]] + [[9.0, 9.0]] * 9)


def test_angle_to_the_first_waypoint_only():
    wp = np.stack([_wp(0.0), _wp(30.0), _wp(-90.0)])
    assert np.allclose(first_waypoint_angle_deg(wp), [0.0, 30.0, -90.0])


def test_path_accuracy_by_hand():
    gt = np.stack([_wp(0), _wp(10), _wp(10), _wp(-5), _wp(179)])
    pred = np.stack([_wp(1.9), _wp(12.5), _wp(8.5), _wp(-3.5), _wp(-179.5)])
    cls = np.array([0, 1, 1, 2, 2])
    # straight: 1.9 deg ok; turn: 2.5 deg off (no), 1.5 (yes); lane change: 1.5 ok, 1.5 across
    # the +-180 wrap ok
    assert np.allclose(path_accuracy(pred, gt, cls), [1.0, 0.5, 1.0])
    assert math.isnan(path_accuracy(pred[:1], gt[:1], cls[:1])[1])


def test_aspect_accuracy_and_table():
    acc = aspect_accuracy({"junction": np.array([1, 0, 1, 1])},
                          {"junction": np.array([1, 0, 0, 1])})
    assert acc == {"junction": 0.75}
    wp = np.stack([_wp(0)] * 2)
    table = open_loop_table(np.array([5, 0]), np.array([5, 1]), wp, wp, np.array([0, 0]),
                            {"junction": np.array([1, 1])}, {"junction": np.array([1, 0])})
    assert table["decision_f1"]["Brake"] == 1.0 and table["decision_f1"]["SpeedLimit"] == 0.0
    assert table["decision_f1"]["SlowDown"] is None
    assert table["path_accuracy_pct"] == {"Straight": 100.0, "Turn": None, "LaneChange": None}
    assert table["aspect_accuracy"] == {"junction": 0.5} and table["samples"] == 2


def test_names_follow_the_enums():
    assert len(DECISION_NAMES) == len(FinalDecision) and len(PATH_NAMES) == len(PathClass)


def test_markdown_puts_ours_beside_the_paper():
    from agent.eval_open import macro_f1, markdown

    ours = {"decision_f1": {"SpeedLimit": 0.5, "Brake": None}, "samples": 10,
            "path_accuracy_pct": {"Straight": 90.0}, "aspect_accuracy": {"junction": 0.8}}
    md = markdown({"run": ours}, "val")
    assert "| metric | run | paper DriveCoT-Agent | paper direct decision |" in md
    assert "| F1 SpeedLimit | 0.50 | 0.87 | 0.61 |" in md
    assert "| F1 Brake | - | 0.84 | 0.41 |" in md
    assert "| path acc. % Straight | 90.0 | 87.2 | 84.1 |" in md
    assert "| accuracy % junction | 80.0 | - | - |" in md
    assert macro_f1(ours) == 0.5
