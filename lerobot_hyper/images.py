"""Image resizing shared by the demo recorders and the policies' visual encoders.

Recorders store frames already resized with this function, and policies resize whatever the simulator renders
with the same function, so a recorded frame and an evaluation frame of the same scene match (up to uint8
rounding).
"""

import torch
import torch.nn.functional as F


def resize_images(images: torch.Tensor, size: int | tuple[int, int]) -> torch.Tensor:
    """Resize float images (..., C, H, W) with antialiased bilinear interpolation; a no-op at the target
    size."""
    height, width = (size, size) if isinstance(size, int) else size
    if images.shape[-2:] == (height, width):
        return images
    lead = images.shape[:-3]
    flat = images.reshape(-1, *images.shape[-3:])
    out = F.interpolate(flat, size=(height, width), mode="bilinear", antialias=True, align_corners=False)
    return out.reshape(*lead, *out.shape[-3:])


def resize_uint8_hwc(frame, size: int | tuple[int, int]):
    """Resize one uint8 (H, W, C) numpy frame the way `resize_images` resizes float CHW tensors."""
    chw = torch.from_numpy(frame.copy()).permute(2, 0, 1).float().div_(255.0)
    out = resize_images(chw, size).clamp_(0.0, 1.0).mul_(255.0).round_().to(torch.uint8)
    return out.permute(1, 2, 0).numpy()
