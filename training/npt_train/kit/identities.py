"""Identity sampler: Anny phenotypes for adults and teenagers of both sexes, spread by Latin hypercube.

Each set is half male, half female (Anny's gender: 0 male, 1 female). Within a set, every continuous
phenotype is stratified: with n identities its range is cut into n equal strata, each holding exactly one
identity (at a uniform point inside), the strata of different phenotypes paired at random. So even the
16 training identities span each range end to end, as the reference's wide shape draws do.
"""

from __future__ import annotations

import numpy as np

from . import schema

# Sets in kit order (identity index = position in this concatenation) and their sizes.
SETS = [("train", 16), ("test", 14), ("val", 8), ("train_ext", 120)]

GENDER_MALE = (0.0, 0.15)
GENDER_FEMALE = (0.85, 1.0)
# Anny age 0.5 is about 13 years and 0.67 about 16 (Anny's own age calibration); 1.0 is old age.
RANGES = {
    "age": (0.5, 1.0),
    "muscle": (0.0, 1.0),
    "weight": (0.0, 0.9),
    "height": (0.1, 0.9),
    "proportions": (0.0, 1.0),
}
# The mid-range identity: the poses' self-intersection check and the arm neutral rotations use it.
MID = np.array([0.5, 0.75, 0.5, 0.45, 0.5, 0.5])


def sample_set(rng: np.random.Generator, n: int) -> np.ndarray:
    """[n, 6] phenotypes in schema.PHENOTYPES order."""
    out = np.zeros((n, len(schema.PHENOTYPES)))
    female = rng.permutation(np.arange(n) % 2 == 1)
    lo = np.where(female, GENDER_FEMALE[0], GENDER_MALE[0])
    hi = np.where(female, GENDER_FEMALE[1], GENDER_MALE[1])
    out[:, 0] = lo + (hi - lo) * rng.random(n)
    for name, (a, b) in RANGES.items():
        strata = (rng.permutation(n) + rng.random(n)) / n
        out[:, schema.PHENOTYPES.index(name)] = a + (b - a) * strata
    return out


def sample_all(seed: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """All identities and each set's indices into them; set k draws from its own stream [seed, k]."""
    blocks, sets, start = [], {}, 0
    for k, (name, n) in enumerate(SETS):
        blocks.append(sample_set(np.random.default_rng([seed, k]), n))
        sets[name] = np.arange(start, start + n, dtype=np.int32)
        start += n
    return np.concatenate(blocks), sets


def description() -> dict:
    return {
        "sets": dict(SETS),
        "gender_male": GENDER_MALE,
        "gender_female": GENDER_FEMALE,
        "ranges": RANGES,
        "sampling": "per set: exactly half each sex (gender uniform in the sex's interval); other phenotypes "
        "Latin-hypercube stratified over their range",
        "mid_identity": dict(zip(schema.PHENOTYPES, MID.tolist())),
        "other_phenotypes": "cupsize, firmness, african, asian, caucasian at Anny's default 0.5",
    }
