"""DriveCoT-Agent (paper section 4, REFERENCE.md section 3).

Six views x T frames -> a shared video backbone per view -> 1x1 conv to d_model and adaptive
average pooling -> tokens + fixed 2D sinusoidal positions + a learnable embedding per view ->
transformer encoder over the tokens of all views -> transformer decoder with learnable task
queries -> one linear layer per head; a GRU rolls out the waypoints from the path token, the
ego speed, the navigation command and the route points (target and, optionally, near point).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from agent.backbones import build_backbone
from agent.config import AgentConfig
from agent.heads import PATH_GROUP, class_heads, query_groups, regression_heads

N_COMMANDS = 7  # RoadOption VOID (-1, mapped to 0) and 1..6
SPEED_SCALE_KMH = 30.0  # ego speed enters the GRU as km/h / 30


def sinusoid_2d(h: int, w: int, dim: int, temperature: float = 10000.0) -> torch.Tensor:
    """Fixed 2D sinusoidal positions (h*w, dim), row-major: the first dim/2 channels encode
    the row, the others the column, each as sines then cosines of geometric frequencies."""
    if dim % 4:
        raise ValueError(f"d_model must be a multiple of 4 for 2D positions, got {dim}")
    freq = temperature ** (-torch.arange(dim // 4, dtype=torch.float32) / (dim // 4))
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float32),
                            torch.arange(w, dtype=torch.float32), indexing="ij")
    parts = [torch.cat([(p.reshape(-1, 1) * freq).sin(), (p.reshape(-1, 1) * freq).cos()], 1)
             for p in (ys, xs)]
    return torch.cat(parts, dim=1)


class WaypointGRU(nn.Module):
    """Auto-regressive waypoints: the hidden state starts from a linear map of (path token,
    ego speed / 30 km/h, one-hot command, route points); each of `n` steps feeds the previous
    waypoint and the route points to a GRU cell and adds the cell's linear output (m). The
    route points are the target point, and the near point after it when `near_point`; their
    input columns come last in both layers (so `widened` can add the near point's)."""

    def __init__(self, d_model: int, hidden: int, n: int, near_point: bool = True):
        super().__init__()
        self.n, self.near_point = n, near_point
        points = 4 if near_point else 2
        self.init = nn.Linear(d_model + 1 + N_COMMANDS + points, hidden)
        self.cell = nn.GRUCell(2 + points, hidden)
        self.out = nn.Linear(hidden, 2)

    def forward(self, token: torch.Tensor, ego_speed_kmh: torch.Tensor, command: torch.Tensor,
                target_point: torch.Tensor, near_point: torch.Tensor) -> torch.Tensor:
        """token (B, d), ego_speed_kmh (B,), command (B,) RoadOption ints, target_point and
        near_point (B, 2) ego frame m (near_point unused without `near_point`) -> waypoints
        (B, n, 2) ego frame m."""
        onehot = F.one_hot(command.long().clamp(min=0), N_COMMANDS).to(token.dtype)
        speed = (ego_speed_kmh / SPEED_SCALE_KMH).unsqueeze(1).to(token.dtype)
        points = (target_point, near_point) if self.near_point else (target_point,)
        route = torch.cat(points, dim=1).to(token.dtype)
        h = self.init(torch.cat([token, speed, onehot, route], dim=1))
        wp = torch.zeros_like(route[:, :2])
        out = []
        for _ in range(self.n):
            h = self.cell(torch.cat([wp, route], dim=1), h)
            wp = wp + self.out(h)
            out.append(wp)
        return torch.stack(out, dim=1)

    @staticmethod
    def widened(state: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
        """A state dict of a GRU without the near point as one with it (`prefix`: the GRU's
        key prefix, e.g. "gru."): the near point's input columns are zero, so the GRU computes
        what the source does until training uses them."""
        out = dict(state)
        for key in (f"{prefix}init.weight", f"{prefix}cell.weight_ih"):
            w = state[key]
            out[key] = torch.cat([w, w.new_zeros(w.shape[0], 2)], dim=1)
        return out


class DriveCoTAgent(nn.Module):
    """The network. Outputs of `forward` (B = batch):
    - every classification head of `agent.heads.class_heads(cfg)`: logits (B, classes);
    - every regression head: the value (B,) in its physical unit (km/h, m);
    - "waypoints": (B, n_waypoints, 2) in the ego frame (x forward, y right), m.
    """

    def __init__(self, cfg: AgentConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        self.backbone = build_backbone(cfg)
        self.proj = nn.Conv2d(self.backbone.out_channels, d, 1)
        self.pool = nn.AdaptiveAvgPool2d(cfg.pool_hw)
        self.register_buffer("pos", sinusoid_2d(*cfg.pool_hw, d), persistent=False)
        self.view_embed = nn.Parameter(torch.randn(cfg.n_views, 1, d) * 0.02)
        layer = dict(d_model=d, nhead=cfg.n_heads, dim_feedforward=cfg.ffn_dim,
                     dropout=cfg.dropout, batch_first=True)
        self.encoder = nn.TransformerEncoder(nn.TransformerEncoderLayer(**layer), cfg.enc_layers,
                                             enable_nested_tensor=False)
        self.decoder = nn.TransformerDecoder(nn.TransformerDecoderLayer(**layer), cfg.dec_layers)
        self.groups = query_groups(cfg)
        self.queries = nn.Parameter(torch.randn(sum(self.groups.values()), d) * 0.02)
        self.class_heads = nn.ModuleDict({h.name: nn.Linear(self.groups[h.group] * d, h.classes)
                                          for h in class_heads(cfg)})
        self.reg_heads = nn.ModuleDict({h.name: nn.Linear(self.groups[h.group] * d, 1)
                                        for h in regression_heads(cfg)})
        self.scales = {h.name: h.scale for h in regression_heads(cfg)}
        self.head_group = {h.name: h.group for h in (*class_heads(cfg), *regression_heads(cfg))}
        self.gru = WaypointGRU(d, cfg.gru_hidden, cfg.n_waypoints, cfg.near_point)

    def frame_features(self, frames: torch.Tensor) -> torch.Tensor:
        """A frozen-trunk backbone's features of single frames: uint8 (N, 3, H, W) ->
        (N, C_k, h, w), resized to the config's resolution first (agent.backbones)."""
        x = frames.float().mul_(1.0 / 255.0)
        if tuple(x.shape[-2:]) != self.cfg.image_hw:
            x = F.interpolate(x, size=self.cfg.image_hw, mode="bilinear", antialias=True,
                              align_corners=False)
        return self.backbone.frame_features(x)

    def tokens(self, images: torch.Tensor) -> torch.Tensor:
        """images uint8 (B, V, T, 3, H, W), or a frozen-trunk backbone's features of them
        float (B, V, T, C_k, h, w) (`frame_features`) -> tokens (B, V*ph*pw, d) with positions
        and view embeddings added. Images not at the config's resolution are resized
        (bilinear)."""
        b, v, t = images.shape[:3]
        if images.is_floating_point():
            z = self.pool(self.proj(self.backbone.from_features(images.flatten(0, 1))))
        else:
            x = images.flatten(0, 1).float().mul_(1.0 / 255.0)  # (B*V, T, 3, H, W)
            if tuple(x.shape[-2:]) != self.cfg.image_hw:
                x = F.interpolate(x.flatten(0, 1), size=self.cfg.image_hw, mode="bilinear",
                                  antialias=True, align_corners=False).view(
                                      b * v, t, 3, *self.cfg.image_hw)
            z = self.pool(self.proj(self.backbone(x)))  # (B*V, d, ph, pw)
        z = z.flatten(2).transpose(1, 2).reshape(b, v, -1, self.cfg.d_model)
        return (z + self.pos + self.view_embed).flatten(1, 2)

    def forward(self, images: torch.Tensor, ego_speed_kmh: torch.Tensor, command: torch.Tensor,
                target_point: torch.Tensor, near_point: torch.Tensor) -> dict[str, torch.Tensor]:
        """images uint8 (B, V, T, 3, H, W) or trunk features (`tokens`); ego_speed_kmh (B,);
        command (B,) RoadOption ints; target_point, near_point (B, 2) ego frame m (the route
        points of `expert.navigation`). Returns the outputs listed in the class docstring."""
        memory = self.encoder(self.tokens(images))
        q = self.decoder(self.queries.expand(memory.shape[0], -1, -1), memory)
        group = dict(zip(self.groups, q.split(list(self.groups.values()), dim=1), strict=True))
        flat = {k: g.flatten(1) for k, g in group.items()}
        out = {name: head(flat[self.head_group[name]]) for name, head in self.class_heads.items()}
        out |= {name: head(flat[self.head_group[name]]).squeeze(1) * self.scales[name]
                for name, head in self.reg_heads.items()}
        out["waypoints"] = self.gru(flat[PATH_GROUP], ego_speed_kmh, command, target_point,
                                     near_point)
        return out


MODEL_INPUTS = ("images", "ego_speed_kmh", "command", "target_point", "near_point")


def model_inputs(batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, ...]:
    """The positional arguments of `DriveCoTAgent.forward` from a batch of the dataset (its
    "features" in place of "images" when it holds them: agent.features)."""
    first = batch["features"] if "features" in batch else batch["images"]
    return (first, *(batch[k] for k in MODEL_INPUTS[1:]))


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
