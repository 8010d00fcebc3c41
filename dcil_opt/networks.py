"""Networks, agnostic to the method: image encoders, measurement encoder, DC3's 2-layer head.

MRE: a LeNet on the occupancy image, concatenated with the raw measurement. SDE: a ResNet18-style
encoder on the RGB image and a 1-layer FCN on the measurement. Both end in DC3's head
(Linear-BatchNorm-ReLU-Dropout twice, hidden 200) and a linear output layer. Smaller widths,
depths and image sizes are configuration, for the smaller profiles.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class NetworkShape:
    """The architecture a training configuration chooses; the sizes come from its data
    (:class:`NetworkConfig`)."""

    encoder: str = "lenet"  # "lenet" or "resnet"
    measurement_hidden: int | None = None  # None: the raw measurement joins the image features
    hidden: int = 200  # DC3
    dropout: float = 0.2
    resnet_width: int = 64  # ResNet18: 64
    resnet_blocks: tuple[int, ...] = (2, 2, 2, 2)  # ResNet18: (2, 2, 2, 2)

    def __post_init__(self) -> None:
        name = type(self).__name__
        if self.encoder not in ("lenet", "resnet"):
            raise ValueError(f"{name}.encoder must be 'lenet' or 'resnet', got {self.encoder!r}")
        for field in ("hidden", "resnet_width"):
            if getattr(self, field) < 1:
                raise ValueError(f"{name}.{field} must be >= 1, got {getattr(self, field)!r}")
        if not 0 <= self.dropout < 1:
            raise ValueError(f"{name}.dropout must be in [0, 1), got {self.dropout!r}")


@dataclass(frozen=True, kw_only=True)
class NetworkConfig(NetworkShape):
    """A network's architecture and the sizes of its inputs and output."""

    image_channels: int
    image_size: int  # px, square
    measurement_size: int
    output_size: int

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("image_channels", "image_size", "measurement_size", "output_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"NetworkConfig.{name} must be >= 1, got {getattr(self, name)!r}")


class LeNetEncoder(nn.Module):
    """LeNet-5 features: two conv-pool stages, then 120 and 84 units."""

    def __init__(self, channels: int):
        super().__init__()
        self.layers = nn.Sequential(
            nn.Conv2d(channels, 6, 5), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(6, 16, 5), nn.ReLU(), nn.MaxPool2d(2),
            nn.AdaptiveAvgPool2d(5), nn.Flatten(),
            nn.Linear(16 * 5 * 5, 120), nn.ReLU(), nn.Linear(120, 84), nn.ReLU(),
        )
        self.output_size = 84

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return self.layers(image)


class _BasicBlock(nn.Module):
    def __init__(self, inputs: int, outputs: int, stride: int):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(inputs, outputs, 3, stride, 1, bias=False), nn.BatchNorm2d(outputs), nn.ReLU(),
            nn.Conv2d(outputs, outputs, 3, 1, 1, bias=False), nn.BatchNorm2d(outputs),
        )
        self.shortcut = (
            nn.Identity() if stride == 1 and inputs == outputs
            else nn.Sequential(nn.Conv2d(inputs, outputs, 1, stride, bias=False), nn.BatchNorm2d(outputs))
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.body(x) + self.shortcut(x))


class ResNetEncoder(nn.Module):
    """ResNet18-style features (He et al. 2016): stem, four stages of basic blocks, global pool."""

    def __init__(self, channels: int, width: int = 64, blocks: tuple[int, ...] = (2, 2, 2, 2)):
        super().__init__()
        layers: list[nn.Module] = [nn.Conv2d(channels, width, 7, 2, 3, bias=False), nn.BatchNorm2d(width),
                                   nn.ReLU(), nn.MaxPool2d(3, 2, 1)]
        inputs = width
        for stage, count in enumerate(blocks):
            outputs = width * 2**stage
            for block in range(count):
                layers.append(_BasicBlock(inputs, outputs, 2 if stage > 0 and block == 0 else 1))
                inputs = outputs
        layers += [nn.AdaptiveAvgPool2d(1), nn.Flatten()]
        self.layers = nn.Sequential(*layers)
        self.output_size = inputs

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return self.layers(image)


class PlanningNetwork(nn.Module):
    """Image + measurement -> ``output_size`` raw outputs (decoded by the method's policy)."""

    def __init__(self, config: NetworkConfig):
        super().__init__()
        self.config = config
        if config.encoder == "lenet":
            self.image_encoder: nn.Module = LeNetEncoder(config.image_channels)
        else:
            self.image_encoder = ResNetEncoder(config.image_channels, config.resnet_width, config.resnet_blocks)
        if config.measurement_hidden is None:
            self.measurement_encoder: nn.Module = nn.Identity()
            measurement_features = config.measurement_size
        else:
            self.measurement_encoder = nn.Sequential(nn.Linear(config.measurement_size, config.measurement_hidden),
                                                     nn.ReLU())
            measurement_features = config.measurement_hidden
        features = self.image_encoder.output_size + measurement_features
        hidden, dropout = config.hidden, config.dropout
        self.head = nn.Sequential(
            nn.Linear(features, hidden), nn.BatchNorm1d(hidden), nn.ReLU(), nn.Dropout(dropout),
            nn.Linear(hidden, hidden), nn.BatchNorm1d(hidden), nn.ReLU(), nn.Dropout(dropout),
            nn.Linear(hidden, config.output_size),
        )
        # Start from the centre of the output range (zero raw output): random initial controls
        # would send the unrolled car metres off its lane, and the correction's first steps
        # would then be as wild as the violations.
        nn.init.zeros_(self.head[-1].weight)
        nn.init.zeros_(self.head[-1].bias)

    def forward(self, image: torch.Tensor, measurement: torch.Tensor) -> torch.Tensor:
        features = torch.cat([self.image_encoder(image), self.measurement_encoder(measurement)], dim=-1)
        return self.head(features)
