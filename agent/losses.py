"""DriveCoT-Agent's losses as the paper gives them (supplementary, "Loss Function & Training"):
focal loss per classification head, L1 on normalised regressions (ego speed / 30 km/h, ahead
relative speed / 10 km/h) and a weighted waypoint L1 with weight 0.1; every other term 1.0.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from agent.config import AgentConfig
from agent.heads import class_heads, regression_heads


def focal_loss(logits: torch.Tensor, target: torch.Tensor, alpha: float, gamma: float
               ) -> torch.Tensor:
    """Mean focal loss -a_t (1 - p_t)^gamma log p_t of logits (B, K) against class indices
    (B,), p = softmax(logits). Binary heads (K = 2: the binary sigmoid focal loss of the logit
    difference) weigh positives by alpha and negatives by 1 - alpha, as the paper's alpha 0.95
    does; multi-class heads have no positive class to weigh (a_t = 1): weighting class 0 by
    0.05 there made the default decisions (speed limit, none) all but unpredictable."""
    logp = F.log_softmax(logits.float(), dim=1).gather(1, target.long().unsqueeze(1)).squeeze(1)
    if logits.shape[1] == 2:
        a = torch.where(target > 0, alpha, 1.0 - alpha)
    else:
        a = torch.ones_like(logp)
    return (-a * (1.0 - logp.exp()).pow(gamma) * logp).mean()


def waypoint_weights(cfg: AgentConfig) -> torch.Tensor:
    """(n_waypoints, 2) weights of the waypoint L1: linear from `waypoint_near_weight` at the
    first waypoint to `waypoint_far_weight` at the last, times the axis weights (x, y); scaled
    to mean 1 so that `waypoint_weight` alone sets the term's size."""
    near = torch.linspace(cfg.waypoint_near_weight, cfg.waypoint_far_weight, cfg.n_waypoints)
    w = near.unsqueeze(1) * torch.tensor(cfg.waypoint_axis_weights)
    return w / w.mean()


def waypoint_l1(pred: torch.Tensor, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Weighted L1 (m) of waypoints (B, L, 2) with weights (L, 2), mean over all entries."""
    return ((pred - target).abs() * weights.to(pred)).mean()


def masked_l1(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None
              ) -> torch.Tensor:
    """Mean |pred - target| over the entries where mask (B,) holds (all when None); 0 when
    none does, so the term still has a gradient path and stays finite."""
    err = (pred - target).abs()
    if mask is None:
        return err.mean()
    m = mask.to(err.dtype)
    return (err * m).sum() / m.sum().clamp(min=1.0)


def agent_loss(out: dict[str, torch.Tensor], batch: dict[str, torch.Tensor], cfg: AgentConfig
               ) -> dict[str, torch.Tensor]:
    """Every loss term by head name plus "waypoints" (unweighted) and "total" (the weighted
    sum). `out` is `DriveCoTAgent.forward`'s output, `batch` the dataset's batch."""
    terms = {h.name: focal_loss(out[h.name], batch[h.name], cfg.focal_alpha, cfg.focal_gamma)
             for h in class_heads(cfg)}
    for h in regression_heads(cfg):
        target = batch[h.name].float().clamp(-h.cap, h.cap) / h.scale
        mask = batch[h.mask].bool() if h.mask else None
        terms[h.name] = masked_l1(out[h.name].float() / h.scale, target, mask)
    terms["waypoints"] = waypoint_l1(out["waypoints"].float(), batch["waypoints"].float(),
                                     waypoint_weights(cfg))
    terms["total"] = cfg.waypoint_weight * terms["waypoints"] + sum(
        v for k, v in terms.items() if k != "waypoints")
    return terms
