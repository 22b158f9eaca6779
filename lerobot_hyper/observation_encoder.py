"""Observation features for generated policies: a ResNet per camera plus the flat state vectors.

This is the only part of a decoupled policy that sees observations; it never sees the instruction.
"""

import copy

import torch
import torchvision
from lerobot.configs.types import FeatureType, PolicyFeature
from torch import Tensor, nn
from torch.nn.utils.fusion import fuse_conv_bn_weights
from torchvision.ops.misc import FrozenBatchNorm2d

from .finite import check_finite
from .images import resize_images

BACKBONE_FEATURE_DIMS = {"resnet18": 512, "resnet34": 512, "resnet50": 2048}


def _group_norm(channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(num_groups=max(1, channels // 16), num_channels=channels)


def build_backbone(name: str, pretrained_weights: str | None, use_group_norm: bool) -> nn.Module:
    """A torchvision ResNet trunk with global average pooling, returning (B, feature_dim).

    Normalisation: pretrained weights keep BatchNorm frozen at the statistics they were trained with (as
    LeRobot's ACT: small robot batches would give other statistics); from scratch, GroupNorm (as LeRobot's
    Diffusion Policy) or, with `use_group_norm=False`, BatchNorm trained as usual.
    """
    if name not in BACKBONE_FEATURE_DIMS:
        raise ValueError(f"vision_backbone='{name}': expected one of {sorted(BACKBONE_FEATURE_DIMS)}.")
    if pretrained_weights is not None:
        norm_layer = FrozenBatchNorm2d
    else:
        norm_layer = _group_norm if use_group_norm else nn.BatchNorm2d
    model = getattr(torchvision.models, name)(weights=pretrained_weights, norm_layer=norm_layer)
    model.fc = nn.Identity()
    return model


# BatchNorm is affine at inference (frozen, or in eval mode): foldable into the convolution before it.
FOLDABLE_NORMS = (FrozenBatchNorm2d, nn.BatchNorm2d)
# (convolution, its norm) attribute pairs of torchvision's ResNet stem and blocks; downsample is
# Sequential(conv, bn).
CONV_NORM_PAIRS = (("conv1", "bn1"), ("conv2", "bn2"), ("conv3", "bn3"))


def _folded(conv: nn.Conv2d, norm: nn.Module) -> nn.Conv2d:
    fused = copy.deepcopy(conv)
    fused.weight, bias = fuse_conv_bn_weights(
        conv.weight, conv.bias, norm.running_mean, norm.running_var, norm.eps, norm.weight, norm.bias
    )
    fused.bias = bias
    return fused


def fold_batch_norm(backbone: nn.Module) -> nn.Module | None:
    """An inference copy of a ResNet with every BatchNorm folded into its convolution (one op instead of two
    per layer, same values up to float rounding), or None when it has no BatchNorm
    (GroupNorm cannot be folded).
    """
    if not any(isinstance(m, FOLDABLE_NORMS) for m in backbone.modules()):
        return None
    folded = copy.deepcopy(backbone).eval()
    for module in folded.modules():
        for conv_name, norm_name in CONV_NORM_PAIRS:
            conv, norm = getattr(module, conv_name, None), getattr(module, norm_name, None)
            if isinstance(conv, nn.Conv2d) and isinstance(norm, FOLDABLE_NORMS):
                setattr(module, conv_name, _folded(conv, norm))
                setattr(module, norm_name, nn.Identity())
        if isinstance(module, nn.Sequential) and len(module) == 2 and isinstance(module[1], FOLDABLE_NORMS):
            module[0], module[1] = _folded(module[0], module[1]), nn.Identity()
    folded.requires_grad_(False)
    return folded


def _state_fingerprint(module: nn.Module) -> tuple[int, ...]:
    """Changes whenever a parameter or buffer is modified in place (optimiser step, load_state_dict,
    copy_)."""
    return tuple(t._version for t in module.state_dict(keep_vars=True).values())


class ObservationEncoder(nn.Module):
    """Concatenates [ResNet(camera_1), ..., ResNet(camera_k), state, environment_state].

    At inference on CPU (eval mode) the ResNets run channels-last (weights and frames NHWC): oneDNN's
    convolutions and the channels-last max-pool and GroupNorm kernels then avoid the per-layer layout reorders
    of NCHW (docs/profiling.md). Only the memory layout changes, not the values. In training mode the weights
    stay contiguous: optimiser states take their parameters' layout, and LeRobot saves them with safetensors,
    which refuses non-contiguous tensors. On other devices (GroupNorm's CUDA kernel wants NCHW) the layout
    stays contiguous; it follows every `.to()` and every `train()` / `eval()`.

    In eval mode, ResNets with BatchNorm (the paper's ImageNet backbone, frozen) run an inference copy with
    the normalisation folded into the convolutions (`fold_batch_norm`), rebuilt whenever their weights change.
    """

    def __init__(
        self,
        input_features: dict[str, PolicyFeature],
        image_size: int,
        backbone: str,
        pretrained_weights: str | None,
        use_group_norm: bool,
    ):
        super().__init__()
        self.image_keys = [k for k, f in input_features.items() if f.type is FeatureType.VISUAL]
        self.vector_keys = [
            k for k, f in input_features.items() if f.type in (FeatureType.STATE, FeatureType.ENV)
        ]
        self.image_size = image_size
        # ModuleDict keys may not contain dots; the camera key maps to its backbone by position.
        self.backbones = nn.ModuleList(
            build_backbone(backbone, pretrained_weights, use_group_norm) for _ in self.image_keys
        )
        self.feature_dim = BACKBONE_FEATURE_DIMS[backbone] * len(self.image_keys) + sum(
            input_features[k].shape[0] for k in self.vector_keys
        )
        self.channels_last_on_cpu = True
        self.fold_batch_norm_at_inference = True
        self._memory_format = torch.contiguous_format
        # Per backbone: (fingerprint, folded inference copy or None); kept outside the module tree (no state).
        self._folded: list[tuple[tuple[int, ...], nn.Module | None] | None] = [None] * len(self.backbones)
        self._set_layout()

    def use_channels_last_on_cpu(self, enabled: bool) -> None:
        """Switch the CPU layout (off: the plain NCHW path, kept to measure and test against)."""
        self.channels_last_on_cpu = enabled
        self._set_layout()

    def _set_layout(self) -> None:
        weight = next((p for p in self.backbones.parameters() if p.dim() == 4), None)
        if weight is None:  # state-only inputs: no backbone
            return
        on_cpu = weight.device.type == "cpu"
        fast = on_cpu and self.channels_last_on_cpu and not self.training
        wanted = torch.channels_last if fast else torch.contiguous_format
        if not weight.is_contiguous(memory_format=wanted):
            self.backbones.to(memory_format=wanted)
        self._memory_format = wanted

    def train(self, mode: bool = True):
        super().train(mode)
        self._set_layout()
        return self

    def _apply(self, fn, recurse=True):
        # .to(device) / .cuda() / .float() land here: choose the layout for the new device before DDP or an
        # optimiser sees the parameters.
        super()._apply(fn, recurse)
        self._folded = [None] * len(self.backbones)  # folded copies stay on their old device / dtype
        self._set_layout()
        return self

    def _inference_backbone(self, index: int) -> nn.Module:
        """Backbone `index`, or in eval mode its BatchNorm-folded copy when it has BatchNorm."""
        backbone = self.backbones[index]
        if self.training or not self.fold_batch_norm_at_inference:
            return backbone
        fingerprint = (*_state_fingerprint(backbone), self._memory_format is torch.channels_last)
        cached = self._folded[index]
        if cached is None or cached[0] != fingerprint:
            folded = fold_batch_norm(backbone)
            if folded is not None:
                folded.to(memory_format=self._memory_format)
            cached = self._folded[index] = (fingerprint, folded)
        return cached[1] if cached[1] is not None else backbone

    def forward(self, batch: dict[str, Tensor]) -> Tensor:
        parts = []
        for index, key in enumerate(self.image_keys):
            image = self._get(batch, key)
            frames = resize_images(image, self.image_size).contiguous(memory_format=self._memory_format)
            parts.append(self._inference_backbone(index)(frames))
        parts += [self._get(batch, key) for key in self.vector_keys]
        return torch.cat(parts, dim=-1)

    @staticmethod
    def _get(batch: dict[str, Tensor], key: str) -> Tensor:
        if key not in batch:
            raise KeyError(
                f"The batch has no '{key}', which this policy was configured with; it has {sorted(batch)}. "
                "Map differently named cameras with --rename_map."
            )
        value = batch[key]
        check_finite(key, value)
        return value
