"""Deterministic pose-to-identity vertex index map, bit-identical to the Rust implementation.

The instance-norm NPT pairs pose feature i with identity vertex i, which needs equal vertex counts. When
the counts differ we pair identity vertex i with pose feature ``idx[i]``, where ``idx`` comes from a seeded
random permutation of the pose vertices, so every pose vertex is used (when Vp <= Vi) and no spatial
order of either mesh leaks into the pairing (the reference pairs meshes in independent random orders too).

Algorithm (all arithmetic on u64, wrapping, i.e. mod 2**64):

* splitmix64: ``state = seed``; ``next()``: ``state += 0x9E3779B97F4A7C15; z = state;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9; z = (z ^ (z >> 27)) * 0x94D049BB133111EB; return z ^ (z >> 31)``.
* Fisher-Yates: ``perm = [0, 1, ..., Vp-1]``; for ``i`` from ``Vp-1`` down to 1:
  ``j = (next() * (i + 1)) >> 64`` (the high word of a 64x64->128 bit product, an unbiased-enough
  map into ``0..=i`` without division), then swap ``perm[i]`` and ``perm[j]``.
* ``idx[i] = perm[i % Vp]`` for ``i`` in ``0..Vi``.
"""

from __future__ import annotations

DEFAULT_RESAMPLE_SEED = 0x4E5054  # "NPT" in ASCII

_MASK = (1 << 64) - 1


class SplitMix64:
    """splitmix64 generator over u64; Python ints with explicit masking emulate wrapping arithmetic."""

    def __init__(self, seed: int):
        self.state = seed & _MASK

    def next(self) -> int:
        self.state = (self.state + 0x9E3779B97F4A7C15) & _MASK
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
        return z ^ (z >> 31)


def resample_indices(num_pose: int, num_identity: int, seed: int = DEFAULT_RESAMPLE_SEED) -> list[int]:
    """Index map of length ``num_identity``: identity vertex i takes pose feature ``result[i]``."""
    if num_pose <= 0:
        raise ValueError("pose mesh must have at least one vertex")
    rng = SplitMix64(seed)
    perm = list(range(num_pose))
    for i in range(num_pose - 1, 0, -1):
        j = (rng.next() * (i + 1)) >> 64
        perm[i], perm[j] = perm[j], perm[i]
    return [perm[i % num_pose] for i in range(num_identity)]
