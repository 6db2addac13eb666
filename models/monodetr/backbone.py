"""torchvision backbone (ResNet or RegNetX) with four levels (strides 8 / 16 / 32 / 64) projected to
``d_model``."""

from __future__ import annotations

import logging
from pathlib import Path

import torch
import torchvision
from torch import Tensor, nn
from torchvision.ops.misc import FrozenBatchNorm2d

log = logging.getLogger(__name__)

# Channels of the stride-8 / 16 / 32 outputs. RegNetX (torchvision's ``regnet_x_*``) is the demo
# recipe's CPU body: with it the whole training step runs 1.54x (1 thread) / 1.20x (2 threads) the
# images/s of the ResNet-18 recipe on the build machine (docs/bench/detector.md).
_CHANNELS = {"resnet18": (128, 256, 512), "resnet34": (128, 256, 512),
             "resnet50": (512, 1024, 2048), "resnet101": (512, 1024, 2048),
             "regnet_x_400mf": (64, 160, 400), "regnet_x_800mf": (128, 288, 672)}


def _groups(channels: int) -> int:
    """GroupNorm groups: 32 (every ResNet width divides), else the largest of 16 / 8 / 4 / 2 that
    divides ``channels`` (RegNetX widths are multiples of 8 or 16, e.g. 400)."""
    for g in (32, 16, 8, 4, 2):
        if channels % g == 0:
            return g
    return 1


def _norm_layer(norm: str):
    if norm == "frozen_bn":
        return FrozenBatchNorm2d
    if norm == "batch_norm":
        return nn.BatchNorm2d
    if norm == "group_norm":
        return lambda c: nn.GroupNorm(_groups(c), c)
    raise ValueError(f"model.backbone.norm must be frozen_bn, batch_norm or group_norm, got {norm!r}")


class Backbone(nn.Module):
    """torchvision ResNet (layer2 / layer3 / layer4) or RegNetX (trunk block2 / block3 / block4):
    feature maps at strides 8 / 16 / 32.

    ``weights=None`` always (nothing can be downloaded); ``pretrained_path`` loads a local
    torchvision state_dict. MonoDETR (``backbone.py``) trains layer2-4 and freezes the stem and
    layer1 of its ImageNet backbone; ``freeze_stem`` does the same (only sensible when pretrained;
    for RegNetX the stem and block1, the stride-4 part).
    """

    def __init__(self, *, name: str, pretrained_path: str | None, norm: str, freeze_stem: bool) -> None:
        super().__init__()
        if name not in _CHANNELS:
            raise ValueError(f"model.backbone.name must be one of {sorted(_CHANNELS)}, got {name!r}")
        net = getattr(torchvision.models, name)(weights=None, norm_layer=_norm_layer(norm))
        if pretrained_path:
            path = Path(pretrained_path)
            if not path.is_file():
                raise FileNotFoundError(f"model.backbone.pretrained_path: no file at {path}")
            state = torch.load(path, map_location="cpu", weights_only=True)
            if isinstance(state, dict) and "state_dict" in state:
                state = state["state_dict"]
            missing, unexpected = net.load_state_dict(state, strict=False)
            missing = [k for k in missing if not k.startswith("fc.")]
            if missing:
                raise ValueError(f"{path}: checkpoint lacks {len(missing)} backbone weights, e.g. {missing[:3]}")
            log.info("loaded pretrained backbone from %s", path)
        else:
            log.info("training backbone from scratch (%s, no pretrained_path)", name)
        if name.startswith("regnet"):
            trunk = net.trunk_output
            self.stem = nn.Sequential(net.stem, trunk.block1)
            self.layer2, self.layer3, self.layer4 = trunk.block2, trunk.block3, trunk.block4
        else:
            self.stem = nn.Sequential(net.conv1, net.bn1, net.relu, net.maxpool, net.layer1)
            self.layer2, self.layer3, self.layer4 = net.layer2, net.layer3, net.layer4
        if freeze_stem:
            for p in self.stem.parameters():
                p.requires_grad_(False)
        self.channels = _CHANNELS[name]

    def forward(self, images: Tensor) -> list[Tensor]:
        """images (B, 3, H, W) normalised -> [C8 (B, c2, H/8, W/8), C16, C32].

        The input takes the memory format of the weights: after ``backbone.to(memory_format=
        torch.channels_last)`` every convolution runs NHWC (no layout reorder per layer); the
        values are the same up to float rounding."""
        first = next(m for m in self.stem.modules() if isinstance(m, nn.Conv2d))
        if first.weight.is_contiguous(memory_format=torch.channels_last) and first.weight.shape[-1] > 1:
            images = images.contiguous(memory_format=torch.channels_last)
        c8 = self.layer2(self.stem(images))
        c16 = self.layer3(c8)
        c32 = self.layer4(c16)
        return [c8, c16, c32]


class InputProjection(nn.Module):
    """Backbone levels -> ``d_model`` channels with GroupNorm(32), plus an extra stride-64 level.

    Deformable DETR / MonoDETR: 1x1 conv + GN per backbone level, and a 3x3 stride-2 conv + GN on
    the last backbone map for the fourth level.
    """

    def __init__(self, *, in_channels: tuple[int, ...], d_model: int) -> None:
        super().__init__()
        self.lateral = nn.ModuleList(
            nn.Sequential(nn.Conv2d(c, d_model, 1), nn.GroupNorm(32, d_model)) for c in in_channels)
        self.extra = nn.Sequential(nn.Conv2d(in_channels[-1], d_model, 3, stride=2, padding=1),
                                   nn.GroupNorm(32, d_model))
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.xavier_uniform_(m.weight, gain=1)
                nn.init.zeros_(m.bias)

    def forward(self, feats: list[Tensor]) -> list[Tensor]:
        """[C8, C16, C32] -> four (B, d_model, Hl, Wl) maps at strides 8 / 16 / 32 / 64."""
        out = [proj(f) for proj, f in zip(self.lateral, feats)]
        out.append(self.extra(feats[-1]))
        return out
