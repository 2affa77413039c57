"""The paper's open-loop metrics (its Table 2) as pure functions on arrays: F1 per final
decision class, path accuracy per path class, accuracy per CoT aspect."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from expert.cot import FinalDecision, PathClass

DECISION_NAMES = ("SpeedLimit", "FollowAhead", "SlowDown", "SlowApproach", "CautiousTurn", "Brake")
PATH_NAMES = ("Straight", "Turn", "LaneChange")


def f1_per_class(pred: np.ndarray, gt: np.ndarray, n_classes: int) -> np.ndarray:
    """F1 (n_classes,) of class predictions (N,) against labels (N,); NaN for a class that
    neither holds."""
    pred, gt = np.asarray(pred), np.asarray(gt)
    out = np.full(n_classes, np.nan)
    for k in range(n_classes):
        tp = np.sum((pred == k) & (gt == k))
        denom = np.sum(pred == k) + np.sum(gt == k)
        if denom:
            out[k] = 2 * tp / denom
    return out


def first_waypoint_angle_deg(waypoints: np.ndarray) -> np.ndarray:
    """Heading (N,) in degrees from the ego to the first (chosen) waypoint of (N, L, 2) ego-frame
    waypoints (x forward, y right: positive to the right)."""
    w = np.asarray(waypoints)[:, 0]
    return np.degrees(np.arctan2(w[:, 1], w[:, 0]))


def path_accuracy(pred_wp: np.ndarray, gt_wp: np.ndarray, path_class: np.ndarray,
                  tol_deg: float = 2.0, n_classes: int = len(PathClass)) -> np.ndarray:
    """Share (n_classes,) of samples per ground-truth path class whose predicted angle to the
    first waypoint is within `tol_deg` of the ground truth's; NaN for an empty class."""
    diff = first_waypoint_angle_deg(pred_wp) - first_waypoint_angle_deg(gt_wp)
    ok = np.abs((diff + 180.0) % 360.0 - 180.0) <= tol_deg
    path_class = np.asarray(path_class)
    return np.array([ok[path_class == k].mean() if np.any(path_class == k) else np.nan
                     for k in range(n_classes)])


def aspect_accuracy(pred: Mapping[str, np.ndarray], gt: Mapping[str, np.ndarray]
                    ) -> dict[str, float]:
    """Accuracy per CoT aspect: the share of samples whose predicted class equals the label,
    for every aspect in `pred` (class indices (N,))."""
    return {k: float(np.mean(np.asarray(v) == np.asarray(gt[k]))) for k, v in pred.items()}


def _named(values: np.ndarray, names: tuple[str, ...], scale: float = 1.0) -> dict:
    return {n: None if np.isnan(v) else round(float(v) * scale, 4)
            for n, v in zip(names, values, strict=True)}


def open_loop_table(final_pred: np.ndarray, final_gt: np.ndarray, pred_wp: np.ndarray,
                    gt_wp: np.ndarray, path_class: np.ndarray,
                    aspects_pred: Mapping[str, np.ndarray], aspects_gt: Mapping[str, np.ndarray]
                    ) -> dict:
    """Table 2 as a dict: "decision_f1" by decision name, "path_accuracy_pct" by path class
    name, "aspect_accuracy" by aspect, and "samples"."""
    return {
        "decision_f1": _named(f1_per_class(final_pred, final_gt, len(FinalDecision)),
                              DECISION_NAMES),
        "path_accuracy_pct": _named(path_accuracy(pred_wp, gt_wp, path_class), PATH_NAMES, 100),
        "aspect_accuracy": aspect_accuracy(aspects_pred, aspects_gt),
        "samples": len(final_gt),
    }
