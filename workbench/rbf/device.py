"""Where the RBF network runs: device selection and scoped, reproducible torch state."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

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


def _set_deterministic_algorithms(mode: bool, warn_only: bool) -> None:
    """The eager-mode flag of ``torch.use_deterministic_algorithms``. The public setter also imports
    ``torch._inductor`` to set the compiler's flag (2 s on a quiet machine, 14 s measured on a busy one,
    once per process); the workbench never compiles, so only the eager flag is set where torch allows."""
    setter = getattr(torch._C, "_set_deterministic_algorithms", None)
    if setter is None:  # pragma: no cover - other torch versions
        torch.use_deterministic_algorithms(mode, warn_only=warn_only)
    else:
        setter(mode, warn_only=warn_only)


@contextlib.contextmanager
def deterministic(seed: int) -> Iterator[None]:
    """Scoped determinism: global torch RNG forked and seeded, deterministic algorithms on; restored after."""
    prev = torch.are_deterministic_algorithms_enabled()
    prev_warn = torch.is_deterministic_algorithms_warn_only_enabled()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        _set_deterministic_algorithms(True, warn_only=True)
        try:
            yield
        finally:
            _set_deterministic_algorithms(prev, warn_only=prev_warn)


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
