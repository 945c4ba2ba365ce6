"""Independent random streams from one seed: a named stream per split or per sensor element, so that
turning one on or off leaves the draws of the others as they were."""

from __future__ import annotations

import hashlib

import torch


def named_seed(seed: int, name: str) -> int:
    """A 63-bit seed for the stream `name` of `seed`, independent across names and seeds."""
    return int.from_bytes(hashlib.sha256(f"{seed}:{name}".encode()).digest()[:8], "little") >> 1


def named_generator(seed: int, name: str) -> torch.Generator:
    """A CPU generator seeded with `named_seed(seed, name)`."""
    return torch.Generator().manual_seed(named_seed(seed, name))
