"""Where the RBF network runs: device selection and scoped, reproducible torch state."""
from __future__ import annotations

import contextlib
from typing import Iterator

import torch

def resolve_device(device: str) -> torch.device:
    """``"cpu"``, ``"cuda"`` (ValueError without a GPU), ``"cuda:N"`` or ``"auto"`` (cuda if present)."""
    if not isinstance(device, str):
        raise ValueError(f"device must be 'cpu', 'cuda' or 'auto', got {device!r}")
    d = device.strip().lower()
    if d == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if d == "cpu":
        return torch.device("cpu")
    if d == "cuda" or d.startswith("cuda:"):
        if not torch.cuda.is_available():
            raise ValueError(f"device={device!r} requested but no CUDA GPU is available; use 'cpu' or 'auto'")
        return torch.device(d)
    raise ValueError(f"device must be 'cpu', 'cuda' or 'auto', got {device!r}")


@contextlib.contextmanager
def deterministic(seed: int) -> Iterator[None]:
    """Scoped determinism: global torch RNG forked and seeded, deterministic algorithms on; restored after."""
    prev = torch.are_deterministic_algorithms_enabled()
    prev_warn = torch.is_deterministic_algorithms_warn_only_enabled()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        torch.use_deterministic_algorithms(True, warn_only=True)
        try:
            yield
        finally:
            torch.use_deterministic_algorithms(prev, warn_only=prev_warn)




@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """torch intra-op threads set to ``n`` inside the block (None: unchanged), restored after."""
    before = torch.get_num_threads()
    try:
        if n is not None:
            torch.set_num_threads(n)
        yield
    finally:
        torch.set_num_threads(before)
