import math

import torch
import torch.nn.functional as F

from agent.heads import class_heads
from agent.losses import agent_loss, focal_loss, masked_l1, waypoint_l1, waypoint_weights
from agent.model import DriveCoTAgent, model_inputs
from tests.agent.helpers import SyntheticDataset, tiny_config


def test_focal_loss_by_hand():
    # p_t = 0.5 for both: positive weighs alpha, negative 1 - alpha, both (1 - 0.5)^2 ln 2
    logits = torch.zeros(2, 2)
    loss = focal_loss(logits, torch.tensor([1, 0]), alpha=0.95, gamma=2.0)
    assert math.isclose(loss.item(), (0.95 + 0.05) / 2 * 0.25 * math.log(2), rel_tol=1e-6)


def test_binary_focal_equals_sigmoid_focal_of_the_logit_difference():
    logits = torch.randn(16, 2)
    target = torch.randint(0, 2, (16,))
    z = logits[:, 1] - logits[:, 0]
    p = torch.sigmoid(z)
    ce = F.binary_cross_entropy_with_logits(z, target.float(), reduction="none")
    p_t = torch.where(target == 1, p, 1 - p)
    a_t = torch.where(target == 1, 0.95, 0.05)
    expected = (a_t * (1 - p_t) ** 2 * ce).mean()
    assert torch.allclose(focal_loss(logits, target, 0.95, 2.0), expected, atol=1e-6)


def test_focal_loss_down_weights_easy_examples():
    target = torch.tensor([2])
    easy = focal_loss(torch.tensor([[0.0, 0.0, 5.0]]), target, 0.95, 2.0)
    hard = focal_loss(torch.tensor([[0.0, 0.0, 0.5]]), target, 0.95, 2.0)
    ce_ratio = F.cross_entropy(torch.tensor([[0.0, 0.0, 5.0]]), target) / F.cross_entropy(
        torch.tensor([[0.0, 0.0, 0.5]]), target)
    assert easy / hard < ce_ratio


def test_waypoint_weights_favour_near_and_lateral():
    w = waypoint_weights(tiny_config())
    assert w.shape == (10, 2)
    assert torch.isclose(w.mean(), torch.tensor(1.0))
    assert (w[:-1] > w[1:]).all()  # nearer weighs more
    assert (w[:, 1] > w[:, 0]).all()  # lateral weighs more
    pred = torch.zeros(1, 10, 2)
    lateral, longitudinal = pred.clone(), pred.clone()
    lateral[0, 0, 1], longitudinal[0, 0, 0] = 1.0, 1.0
    assert waypoint_l1(pred, lateral, w) > waypoint_l1(pred, longitudinal, w)


def test_masked_l1_ignores_masked_entries_and_stays_finite_when_all_are():
    pred, target = torch.tensor([1.0, 5.0]), torch.tensor([0.0, 0.0])
    assert masked_l1(pred, target, torch.tensor([True, False])).item() == 1.0
    assert masked_l1(pred, target, torch.tensor([False, False])).item() == 0.0
    assert masked_l1(pred, target, None).item() == 3.0


def _accuracy(out, batch, cfg) -> float:
    return torch.stack([(out[h.name].argmax(1) == batch[h.name]).float().mean()
                        for h in class_heads(cfg)]).mean().item()


def _overfit(cfg, steps: int = 100) -> tuple[dict, dict, float, float]:
    torch.manual_seed(0)
    batch = torch.utils.data.default_collate(list(SyntheticDataset(8, seed=3)))
    model = DriveCoTAgent(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    model.eval()
    with torch.no_grad():
        out0 = model(*model_inputs(batch))
    first, acc0 = agent_loss(out0, batch, cfg), _accuracy(out0, batch, cfg)
    model.train()
    for _ in range(steps):
        loss = agent_loss(model(*model_inputs(batch)), batch, cfg)["total"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    with torch.no_grad():
        out = model(*model_inputs(batch))
    return first, agent_loss(out, batch, cfg), acc0, _accuracy(out, batch, cfg)


def test_loss_is_finite_and_overfitting_a_tiny_batch_works():
    cfg = tiny_config()
    first, last, acc0, acc = _overfit(cfg)
    assert all(torch.isfinite(v) for v in first.values())
    assert set(first) >= {"collision_hazard", "ahead_rel_speed_kmh", "waypoints", "total"}
    assert last["total"] < 0.5 * first["total"]
    assert last["waypoints"] < first["waypoints"]
    assert acc > acc0 and acc > 0.85


def test_direct_variant_overfits_its_decision_head():
    cfg = tiny_config(direct_decision=True)
    first, last, acc0, acc = _overfit(cfg)
    assert set(first) == {"final_decision", "waypoints", "total"}
    assert last["total"] < 0.5 * first["total"] and acc > acc0


def test_multi_class_heads_are_not_alpha_weighted():
    logits = torch.zeros(2, 3)
    a = focal_loss(logits, torch.tensor([0, 0]), alpha=0.95, gamma=2.0)
    b = focal_loss(logits, torch.tensor([2, 1]), alpha=0.95, gamma=2.0)
    assert torch.isclose(a, b)  # class 0 costs what any class costs
    binary = torch.zeros(1, 2)
    pos = focal_loss(binary, torch.tensor([1]), alpha=0.95, gamma=2.0)
    neg = focal_loss(binary, torch.tensor([0]), alpha=0.95, gamma=2.0)
    assert torch.isclose(pos / neg, torch.tensor(19.0))
