import importlib.util

import pytest
import torch
from torch import nn

from agent.backbones import BACKBONES, build_backbone, register_backbone
from agent.config import get_config
from agent.heads import COT_CLASS_HEADS, COT_REGRESSION_HEADS
from agent.model import DriveCoTAgent, model_inputs, sinusoid_2d
from tests.agent.helpers import HW, SyntheticDataset, tiny_config

HAS_TORCHVISION = importlib.util.find_spec("torchvision") is not None


def _batch(n: int = 2, hw: tuple[int, int] = HW) -> dict[str, torch.Tensor]:
    return torch.utils.data.default_collate([SyntheticDataset(n, hw=hw)[i] for i in range(n)])


def test_every_head_has_its_shape():
    cfg = tiny_config()
    out = DriveCoTAgent(cfg).eval()(*model_inputs(_batch(3)))
    for h in COT_CLASS_HEADS:
        assert out[h.name].shape == (3, h.classes), h.name
    for h in COT_REGRESSION_HEADS:
        assert out[h.name].shape == (3,), h.name
    assert out["waypoints"].shape == (3, cfg.n_waypoints, 2)
    assert "final_decision" not in out
    assert all(torch.isfinite(v).all() for v in out.values())


def test_direct_decision_variant_has_only_the_decision_head_and_waypoints():
    out = DriveCoTAgent(tiny_config(direct_decision=True))(*model_inputs(_batch(2)))
    assert set(out) == {"final_decision", "waypoints"}
    assert out["final_decision"].shape == (2, 6)


def test_images_at_another_resolution_are_resized():
    model = DriveCoTAgent(tiny_config()).eval()
    tokens = model.tokens(_batch(1, hw=(45, 80))["images"])
    assert tokens.shape == (1, 6 * 1 * 2, 32)


def test_collision_queries_are_configurable_and_feed_the_collision_heads():
    model = DriveCoTAgent(tiny_config(collision_queries=5))
    assert model.groups["collision"] == 5
    assert model.class_heads["collision_hazard"].in_features == 5 * 32


def test_sinusoid_positions_are_fixed_and_distinct():
    pos = sinusoid_2d(7, 7, 64)
    assert pos.shape == (49, 64)
    assert torch.cdist(pos, pos).add(torch.eye(49)).min() > 0.1
    assert torch.equal(pos, sinusoid_2d(7, 7, 64))
    with pytest.raises(ValueError):
        sinusoid_2d(2, 2, 30)


def test_view_embeddings_are_learned_and_positions_are_not():
    model = DriveCoTAgent(tiny_config())
    names = {n for n, _ in model.named_parameters()}
    assert "view_embed" in names and "pos" not in names
    assert model.view_embed.shape[0] == 6


def test_backbone_registry_fails_on_duplicates_and_unknown_names():
    with pytest.raises(ValueError, match="twice"):
        register_backbone("light_video")(lambda cfg: nn.Identity())
    with pytest.raises(KeyError, match="unknown backbone"):
        build_backbone(tiny_config(backbone="no_such_backbone"))
    assert {"light_video", "video_swin_t"} <= set(BACKBONES)


def test_light_backbone_has_stride_32():
    net = build_backbone(get_config("cpu-small"))
    assert net(torch.rand(2, 3, 3, 128, 224)).shape == (2, net.out_channels, 4, 7)


@pytest.mark.skipif(not HAS_TORCHVISION, reason="torchvision (extra `video`) not installed")
def test_video_swin_t_backbone_and_local_weights(tmp_path):
    from torchvision.models.video import swin3d_t

    reference = swin3d_t()
    path = tmp_path / "swin3d_t.pt"
    torch.save(reference.state_dict(), path)
    net = build_backbone(get_config("paper", pretrained_path=str(path))).eval()
    assert torch.equal(net.patch_embed.proj.weight, reference.patch_embed.proj.weight)
    with torch.inference_mode():
        f = net(torch.rand(1, 3, 3, 64, 96))
    assert f.shape == (1, 768, 2, 3)


def test_the_near_point_steers_the_waypoints_and_a_run_without_it_widens_exactly():
    """With `near_point` the waypoints depend on the near route point; a model with it starts
    from one without (agent.checkpoint.init_state, drivecot-train --init) computing the same."""
    from agent.checkpoint import init_state

    torch.manual_seed(0)
    batch = _batch(2)
    narrow = DriveCoTAgent(tiny_config(near_point=False)).eval()
    wide = DriveCoTAgent(tiny_config()).eval()
    with pytest.raises(RuntimeError, match="size mismatch"):
        wide.load_state_dict(narrow.state_dict())
    wide.load_state_dict(init_state(wide, narrow))
    moved = batch | {"near_point": batch["near_point"] + torch.tensor([0.0, 3.0])}
    with torch.inference_mode():
        a, b = narrow(*model_inputs(batch)), wide(*model_inputs(moved))
        assert torch.equal(a["waypoints"], narrow(*model_inputs(moved))["waypoints"])
        for k in a:
            assert torch.allclose(a[k], b[k], atol=1e-6), k
        fresh = DriveCoTAgent(tiny_config()).eval()
        assert not torch.allclose(fresh(*model_inputs(batch))["waypoints"],
                                  fresh(*model_inputs(moved))["waypoints"])


def test_a_run_saved_before_the_near_point_loads_without_it(tmp_path):
    """save_model writes every AgentConfig field, so a run's config.json without
    "near_point" is from before the field: it loads (strictly) as a model without it."""
    import json

    from agent.checkpoint import CONFIG_FILE, load_model, save_model

    old = DriveCoTAgent(tiny_config(near_point=False))
    save_model(tmp_path, old, old.cfg)
    values = json.loads((tmp_path / CONFIG_FILE).read_text())
    del values["near_point"]
    (tmp_path / CONFIG_FILE).write_text(json.dumps(values))
    assert load_model(tmp_path).cfg.near_point is False
    new = DriveCoTAgent(tiny_config())
    save_model(tmp_path / "new", new, new.cfg)
    assert load_model(tmp_path / "new").cfg.near_point is True
