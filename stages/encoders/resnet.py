"""ResNet-152 (He et al. 2016) with torchvision's parameter names, pooled to 2,048 features.

The features every R2R codebase was built on (EnvDrop, Recurrent-VLN-BERT: ``ResNet-152-imagenet``)
are the global-average-pooled output of an ImageNet ResNet-152. torchvision's own module does not
import beside torch 2.13 here, so the architecture is written out; its ``state_dict`` keys are
torchvision's (``conv1``, ``bn1``, ``layer1.0.conv1`` ... ``layer4.2.downsample.1``, ``fc``), so a
torchvision ImageNet weights file (``resnet152-*.pth``) loads with ``strict=True``.
"""
from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from stages.lib.precision import autocast

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
RESNET152_BLOCKS = (3, 8, 36, 3)


class Bottleneck(nn.Module):
    """1x1 -> 3x3 (stride here, as torchvision's v1.5) -> 1x1, times 4 channels, plus the shortcut."""

    expansion = 4

    def __init__(self, in_ch: int, width: int, stride: int = 1):
        super().__init__()
        out_ch = width * self.expansion
        self.conv1 = nn.Conv2d(in_ch, width, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(width)
        self.conv2 = nn.Conv2d(width, width, 3, stride=stride, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(width)
        self.conv3 = nn.Conv2d(width, out_ch, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(out_ch)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = None
        if stride != 1 or in_ch != out_ch:
            self.downsample = nn.Sequential(nn.Conv2d(in_ch, out_ch, 1, stride=stride, bias=False), nn.BatchNorm2d(out_ch))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        return self.relu(out + (x if self.downsample is None else self.downsample(x)))


class ResNet(nn.Module):
    def __init__(self, blocks: tuple[int, ...] = RESNET152_BLOCKS, num_classes: int = 1000):
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, 7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, stride=2, padding=1)
        in_ch = 64
        for k, (n, width) in enumerate(zip(blocks, (64, 128, 256, 512))):
            layer = []
            for i in range(n):
                layer.append(Bottleneck(in_ch, width, stride=2 if (i == 0 and k > 0) else 1))
                in_ch = width * Bottleneck.expansion
            setattr(self, f"layer{k + 1}", nn.Sequential(*layer))
        self.avgpool = nn.AdaptiveAvgPool2d(1)
        self.fc = nn.Linear(in_ch, num_classes)  # kept so that ImageNet weights load strictly
        self.feature_dim = in_ch

    def pooled(self, x: torch.Tensor) -> torch.Tensor:
        """(N, 2048) global-average-pooled features of normalised images (N, 3, H, W)."""
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return torch.flatten(self.avgpool(x), 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc(self.pooled(x))


class ResNetEncoder(nn.Module):
    """The features stage's image encoder: views in [0, 1] -> pooled ResNet features.

    Channels-last, in bf16 where the device multiplies it natively (``stages.lib.precision``): on
    this project's 2-core CPU 0.41 viewpoints/s at 224 x 224 against fp32's 0.14 (0.66 of the bf16
    matrix-product rate; ``bench/bench_encoders.py``), the pooled features within 0.3% of fp32's
    (relative norm of the difference)."""

    def __init__(self, net: ResNet, image_size: tuple[int, int]):
        super().__init__()
        self.net = net.eval().to(memory_format=torch.channels_last)
        self.image_size = tuple(image_size)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1))

    def encode_image(self, views: torch.Tensor) -> torch.Tensor:
        x = ((views - self.mean) / self.std).contiguous(memory_format=torch.channels_last)
        with autocast(x.device):
            return self.net.pooled(x).float()


def load_resnet152(weights: str | Path, image_size: tuple[int, int], device: str) -> ResNetEncoder:
    """ResNet-152 from a torchvision ImageNet ``state_dict`` file (``weights_only`` load, strict keys)."""
    from schemas.errors import DataError

    path = Path(weights)
    if not path.is_file():
        raise DataError(path, "-", "features.weights", "no ResNet-152 weights file (torchvision's ImageNet resnet152 .pth)")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # a truncated or non-torch file: say which
        raise DataError(path, "-", "features.weights", f"not a torch state_dict: {exc}") from None
    net = ResNet()
    try:
        net.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise DataError(path, "-", "features.weights", f"not torchvision ResNet-152 weights: {str(exc)[:300]}") from None
    return ResNetEncoder(net, image_size).to(device)
