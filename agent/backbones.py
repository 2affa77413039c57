"""Video backbones for DriveCoT-Agent, in a registry filled by `@register_backbone(name)`.

A backbone maps one view's video, float (N, T, 3, H, W) in [0, 1] (current frame last), to a
feature map (N, C, H/32, W/32) with C = its `out_channels`; it normalises the pixels itself
with the statistics it was (pre)trained with.

A backbone with a frozen per-frame trunk (`FrozenTrunk`, e.g. `effnet_lite0`) also has
`frame_features(frames) -> trunk features` and `from_features(features) -> map`: the trunk's
output of a frame never changes, so training can compute it once per dataset frame
(agent.features) and the closed-loop driver once per rendered frame.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Callable
from itertools import pairwise
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from agent.config import AgentConfig
from agent.efficientnet import EfficientNetLite0, block_specs, pretrained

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


class FrozenTrunk(nn.Module):
    """EfficientNet-Lite0's stem and first `blocks` blocks, frozen: no gradients, batch norm
    always in eval mode (its ImageNet statistics). It runs as a copy with every batch norm
    folded into its conv, traced and frozen for inference per input shape (FrozenTrunk._graph;
    within float32 rounding of the plain network); the copy is not part of the state dict and
    is rebuilt after a state dict is loaded.

    fine: the index of a stride-16 block whose output is kept too, folded 2x2 into channels
    (space to depth) and put before the last block's channels: one (N, 4 C_fine + C_k, H/32,
    W/32) map with the finer detail of small things (lights, signs, people far away) at the
    same grid; None: the last block's output only."""

    def __init__(self, net: EfficientNetLite0, blocks: int, fine: int | None = None):
        super().__init__()
        self.net = net
        self.blocks = blocks
        self.fine = fine
        self._fast: list[EfficientNetLite0] = []  # a list: not a registered submodule
        self._graphs: dict[tuple[int, ...], torch.jit.ScriptModule] = {}  # by input shape
        for p in self.parameters():
            p.requires_grad_(False)
        self.register_load_state_dict_post_hook(lambda module, _: module._drop_fast())

    def _drop_fast(self) -> None:
        self._fast.clear()
        self._graphs.clear()

    def train(self, mode: bool = True) -> FrozenTrunk:
        return super().train(False)

    def _fused(self) -> EfficientNetLite0:
        if not self._fast:
            net = copy.deepcopy(self.net).eval()
            pairs = [(net, "_conv_stem", "_bn0")] + [
                (b, conv, bn) for b in net._blocks for conv, bn in (
                    ("_expand_conv", "_bn0"), ("_depthwise_conv", "_bn1"),
                    ("_project_conv", "_bn2")) if hasattr(b, conv)]
            for m, conv, bn in pairs:
                setattr(m, conv, fuse_conv_bn_eval(getattr(m, conv), getattr(m, bn)))
                setattr(m, bn, nn.Identity())
            self._fast.append(net)
        return self._fast[0]

    def _graph(self, frames: torch.Tensor) -> torch.jit.ScriptModule:
        """The folded trunk traced for the shape of `frames` and frozen for inference (oneDNN
        convolutions with their ReLU6 fused: about 2x the eager network's speed on a CPU;
        other devices run the folded network eagerly);
        one graph per input shape, made at its first use."""
        key = tuple(frames.shape)
        if key not in self._graphs:
            with warnings.catch_warnings():  # the fine map's padding is traced as constants
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                traced = torch.jit.trace(TrunkPass(self._fused(), self.blocks, self.fine).eval(),
                                         frames, check_trace=False)
            self._graphs[key] = torch.jit.optimize_for_inference(torch.jit.freeze(traced))
        return self._graphs[key]

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        """frames float (N, 3, H, W) in [0, 1] -> (N, C, H/32, W/32), contiguous (C: the
        channels of the last frozen block, plus 4x the fine block's)."""
        with torch.no_grad():
            x = frames.float().contiguous()
            if x.device.type != "cpu":  # the traced graph is the CPU's fast path
                return TrunkPass(self._fused(), self.blocks, self.fine)(x).contiguous()
            return self._graph(x)(x).contiguous()


class TrunkPass(nn.Module):
    """What FrozenTrunk computes, on its folded network (traced by FrozenTrunk._graph)."""

    def __init__(self, net: EfficientNetLite0, blocks: int, fine: int | None):
        super().__init__()
        self.net, self.blocks, self.fine = net, blocks, fine

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        net = self.net
        if self.fine is None:
            return net.features(x, slice(0, self.blocks))
        fine = net.features(x, slice(0, self.fine + 1))
        x = fine
        for b in net._blocks[self.fine + 1: self.blocks]:
            x = b(x)
        h, w = x.shape[-2:]  # the fine map padded to 2h x 2w, then 2x2 into channels
        fine = F.pad(fine, (0, 2 * w - fine.shape[-1], 0, 2 * h - fine.shape[-2]))
        return torch.cat([F.pixel_unshuffle(fine, 2), x], dim=1)


FINE_BLOCK = 10  # EfficientNet-Lite0's last stride-16 block (112 channels)
TRUNK_CHANNELS = block_specs()[-1][1]  # its last block's 320 channels (stride 32)


class PretrainedVideoNet(nn.Module):
    """A per-frame ImageNet EfficientNet-Lite0 trunk (frozen but for its last
    `trainable_blocks` blocks, which are fine-tuned) and a temporal fusion: the T frames'
    320-channel maps (with `multiscale`, the stride-16 block's 112 channels folded in too:
    FrozenTrunk) concatenated and mixed by a 1x1 conv (+ BN + ReLU) to `out_channels`.
    Its classifier (`_conv_head`, `_fc`) is not used."""

    def __init__(self, cfg: AgentConfig):
        super().__init__()
        if not 0 <= cfg.trainable_blocks <= 16:
            raise ValueError(f"trainable_blocks must be in 0..16, got {cfg.trainable_blocks}")
        if cfg.multiscale and cfg.trainable_blocks:
            raise ValueError("multiscale features need a frozen trunk (trainable_blocks 0)")
        net = pretrained(cfg.pretrained_path) if cfg.pretrained else EfficientNetLite0()
        k = 16 - cfg.trainable_blocks
        self.tail = nn.Sequential(*net._blocks[k:])
        net._conv_head = net._bn1 = net._fc = None  # not used: not in the state dict
        net._blocks = net._blocks[:k]
        self.trunk = FrozenTrunk(net, k, FINE_BLOCK if cfg.multiscale else None)
        channels = TRUNK_CHANNELS + (4 * block_specs()[FINE_BLOCK][1] if cfg.multiscale else 0)
        self.out_channels = cfg.backbone_widths[0] if cfg.backbone_widths else 256
        self.fuse = _conv(cfg.n_frames * channels, self.out_channels, k=1)

    def frame_features(self, frames: torch.Tensor) -> torch.Tensor:
        """frames float (N, 3, H, W) in [0, 1] -> trunk features (N, C_k, H/32, W/32)."""
        return self.trunk(frames)

    def widened_fuse(self, coarse_weight: torch.Tensor) -> torch.Tensor:
        """The fusion's input weights of a single-scale trunk (out, T * 320, 1, 1) laid
        out for this multiscale one (out, T * (448 + 320), 1, 1): each frame's 320 channels
        keep their weights, its stride-16 channels (first in the frame's block: FrozenTrunk)
        start at zero, so the widened network computes what the single-scale one does."""
        out, wide = self.fuse[0].weight.shape[:2]
        c = TRUNK_CHANNELS
        t = coarse_weight.shape[1] // c
        if self.trunk.fine is None or coarse_weight.shape[1] != t * c or wide % t:
            raise ValueError(f"widened_fuse: weights {tuple(coarse_weight.shape)} are no "
                             f"single-scale fusion for this {tuple(self.fuse[0].weight.shape)}")
        fine = wide // t - c
        w = coarse_weight.new_zeros(out, t, fine + c, *coarse_weight.shape[2:])
        w[:, :, fine:] = coarse_weight.view(out, t, c, *coarse_weight.shape[2:])
        return w.flatten(1, 2)

    def from_features(self, features: torch.Tensor) -> torch.Tensor:
        """Trunk features (N, T, C_k, h, w) (any float dtype) -> (N, out_channels, h, w)."""
        n, t = features.shape[:2]
        x = self.tail(features.flatten(0, 1).float())
        return self.fuse(x.reshape(n, t * x.shape[1], *x.shape[2:]))

    def forward(self, video: torch.Tensor) -> torch.Tensor:
        """video (N, T, 3, H, W) in [0, 1] -> features (N, out_channels, H/32, W/32)."""
        n, t = video.shape[:2]
        f = self.frame_features(video.flatten(0, 1))
        return self.from_features(f.view(n, t, *f.shape[1:]))


@register_backbone("effnet_lite0")
def _effnet_lite0(cfg: AgentConfig) -> nn.Module:
    return PretrainedVideoNet(cfg)
