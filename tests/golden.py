"""The golden clips of the shipped generators (``tests/data/golden_clips.npz``).

For each shipped model (``P`` persons): ``{P}p_actions`` (the actions sampled),
``{P}p_{a}_{seed}`` (joints, every 4th frame, of action ``a`` at latent seeds 0 and 7),
``{P}p_sha256`` (the weights file they were sampled from) and ``{P}p_commit`` (the commit
that sampled them). `tests/test_kernels.py` checks that today's code samples the shipped
files as that commit did. After shipping a new model, rewrite its entries:

    python -m tests.golden P [P ...]      # e.g. python -m tests.golden 1

Entries of the other models are kept as they are.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

GOLDEN = Path(__file__).parent / "data" / "golden_clips.npz"
SEEDS = (0, 7)
ACTIONS = {1: "punch", 2: "follow", 3: "gather", 4: "gather", 5: "gather"}


def weights_sha256(persons: int) -> str:
    from core.data.cache import file_sha256
    from core.sampling import default_model_path

    return file_sha256(default_model_path(persons))


def sample_entries(persons: int) -> dict[str, np.ndarray]:
    from core.sampling import MotionSampler

    sampler = MotionSampler.load_default(persons)
    actions = (ACTIONS[persons],)
    entries = {f"{persons}p_actions": np.array(actions)}
    for a, action in enumerate(actions):
        for seed in SEEDS:
            entries[f"{persons}p_{a}_{seed}"] = sampler.sample(action, seed).joints[:, ::4]
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, check=True).stdout.strip()  # fmt: skip
    entries[f"{persons}p_sha256"] = np.array(weights_sha256(persons))
    entries[f"{persons}p_commit"] = np.array(commit)
    return entries


def main(argv: list[str]) -> None:
    kept = dict(np.load(GOLDEN)) if GOLDEN.exists() else {}
    for persons in map(int, argv):
        kept = {k: v for k, v in kept.items() if not k.startswith(f"{persons}p_")}
        kept.update(sample_entries(persons))
    np.savez(GOLDEN, **kept)
    print(f"wrote {GOLDEN}")


if __name__ == "__main__":
    main(sys.argv[1:])
