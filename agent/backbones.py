"""Video backbones for DriveCoT-Agent, in a registry filled by `@register_backbone(name)`.

A backbone maps one view's video, float (N, T, 3, H, W) in [0, 1] (current frame last), to a
feature map (N, C, H/32, W/32) with C = its `out_channels`; it normalises the pixels itself
with the statistics it was (pre)trained with.
"""

from __future__ import annotations

from collections.abc import Callable
from itertools import pairwise
from pathlib import Path

import torch
from torch import nn

from agent.config import AgentConfig

BACKBONES: dict[str, Callable[[AgentConfig], nn.Module]] = {}


def register_backbone(name: str) -> Callable[[Callable[[AgentConfig], nn.Module]],
                                             Callable[[AgentConfig], nn.Module]]:
    """Decorator: registers a backbone factory `fn(cfg) -> nn.Module`; fails on a duplicate."""

    def wrap(fn: Callable[[AgentConfig], nn.Module]) -> Callable[[AgentConfig], nn.Module]:
        if name in BACKBONES:
            raise ValueError(f"backbone {name!r} registered twice")
        BACKBONES[name] = fn
        return fn

    return wrap


def build_backbone(cfg: AgentConfig) -> nn.Module:
    if cfg.backbone not in BACKBONES:
        raise KeyError(f"unknown backbone {cfg.backbone!r}; known: {sorted(BACKBONES)}")
    return BACKBONES[cfg.backbone](cfg)


class Normalize(nn.Module):
    """(x - mean) / std per RGB channel of (..., 3, H, W) images, as one multiply-add."""

    def __init__(self, mean: tuple[float, float, float], std: tuple[float, float, float]):
        super().__init__()
        scale = 1.0 / torch.tensor(std)
        self.register_buffer("scale", scale.view(3, 1, 1), persistent=False)
        self.register_buffer("shift", (-torch.tensor(mean) * scale).view(3, 1, 1),
                             persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.addcmul(self.shift, x, self.scale)


def _conv(c_in: int, c_out: int, k: int = 3, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, k, stride, (k - 1) // 2 if k % 2 else 0,
                                   bias=False),
                         nn.BatchNorm2d(c_out), nn.ReLU(inplace=True))


class LightVideoNet(nn.Module):
    """A small video CNN that trains on a CPU. widths = (w0, w1, w2, ...): each frame is
    patchified (4x4, stride 4) to w0 channels and refined by a 3x3 conv to w1; the T frames'
    maps are fused by a 1x1 conv over their concatenation (motion enters here, as learned frame
    differences); then one stage per further width: a stride-2 3x3 conv and a 3x3 conv with a
    residual connection. Stride 4 * 2^(len(widths) - 2); widths of length 5 give stride 32.
    It needs no pixel normalisation: the patchify conv has no padding and is followed by batch
    norm, which removes any per-channel affine map of its input.
    """

    def __init__(self, widths: tuple[int, ...], n_frames: int):
        super().__init__()
        if len(widths) < 3:
            raise ValueError(f"LightVideoNet needs at least 3 widths, got {widths}")
        self.frame = nn.Sequential(_conv(3, widths[0], k=4, stride=4), _conv(widths[0], widths[1]))
        self.fuse = _conv(n_frames * widths[1], widths[1], k=1)
        self.down = nn.ModuleList(_conv(a, b, stride=2) for a, b in pairwise(widths[1:]))
        self.refine = nn.ModuleList(_conv(b, b) for b in widths[2:])
        self.out_channels = widths[-1]

    def forward(self, video: torch.Tensor) -> torch.Tensor:
        """video (N, T, 3, H, W) in [0, 1] -> features (N, C, H/32, W/32)."""
        n, t = video.shape[:2]
        f = self.frame(video.flatten(0, 1))  # (N*T, w1, H/4, W/4)
        x = self.fuse(f.view(n, t * f.shape[1], *f.shape[2:]))
        for down, refine in zip(self.down, self.refine, strict=True):
            x = down(x)
            x = x + refine(x)
        return x


@register_backbone("light_video")
def _light_video(cfg: AgentConfig) -> nn.Module:
    return LightVideoNet(cfg.backbone_widths or (16, 32, 64, 96, 128), cfg.n_frames)


class VideoSwinT(nn.Module):
    """The paper's backbone: torchvision's Video Swin-T (`swin3d_t`, C=768, stride 32) without
    its classification head; the temporal axis of its last stage is averaged. Pretrained
    weights (torchvision's Swin3D_T Kinetics-400 state dict) come only from a local file.
    Needs the extra `video` (torchvision 0.28.0, the release matching torch 2.13.0); with the
    CPU build of torch install torchvision's CPU wheel too (PyPI's needs the CUDA build)."""

    def __init__(self, pretrained_path: str | None):
        super().__init__()
        from torchvision.models.video import swin3d_t  # the optional extra `video`

        swin = swin3d_t()
        if pretrained_path is not None:
            swin.load_state_dict(torch.load(Path(pretrained_path), map_location="cpu",
                                            weights_only=True))
        self.norm = Normalize((0.43216, 0.394666, 0.37645), (0.22803, 0.22145, 0.216989))
        self.patch_embed, self.features, self.out_norm = swin.patch_embed, swin.features, swin.norm
        self.out_channels = swin.num_features

    def forward(self, video: torch.Tensor) -> torch.Tensor:
        """video (N, T, 3, H, W) in [0, 1] -> features (N, 768, H/32, W/32)."""
        x = self.norm(video).transpose(1, 2)  # (N, 3, T, H, W)
        x = self.out_norm(self.features(self.patch_embed(x)))  # (N, T/2, H/32, W/32, C)
        return x.mean(dim=1).permute(0, 3, 1, 2)


@register_backbone("video_swin_t")
def _video_swin_t(cfg: AgentConfig) -> nn.Module:
    return VideoSwinT(cfg.pretrained_path)
