"""Start the app from ``main.py``: pick the embedded default model and open the window."""

from __future__ import annotations

import argparse
import sys

from app.main_window import run_app
from core.motion import Motion
from core.sampling import MotionSampler, SamplingError


def launch(args: argparse.Namespace) -> int:
    """Open the window on a sample of the default model for ``args.persons``."""
    try:
        sampler = MotionSampler.load_default(args.persons)
        action = args.action or sampler.class_names[0]
        sampler.action_index(action)  # fail early with the list of known actions
    except (SamplingError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    def make_motion() -> Motion:
        return sampler.sample(action, seed=0)

    return run_app(sys.argv[:1], make_motion, screenshot=args.screenshot)
