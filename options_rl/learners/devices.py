"""Where a selector's networks live: SB3's device choice, with the errors SB3 leaves out."""

from __future__ import annotations

import torch
from stable_baselines3.common.utils import get_device

__all__ = ["resolve_device"]


def resolve_device(device: str | torch.device) -> torch.device:
    """SB3's device choice ("auto": CUDA when available, else the CPU); an explicit "cuda" where
    there is none is refused (SB3 would fall back to the CPU without a word)."""
    if isinstance(device, str) and device not in ("cpu", "auto") and not device.startswith("cuda"):
        raise ValueError(f"device={device!r}: expected 'cpu', 'cuda', 'cuda:N' or 'auto'")
    if str(device).startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"device={device!r}: no CUDA device is available here (use 'cpu' or 'auto')")
    return get_device(device)
