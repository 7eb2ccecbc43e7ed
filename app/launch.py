"""Start the app from ``main.py``: choose the model and action, open the window.

Without ``--action`` and with the default ``--persons 1``, the last session's model and
action come back from the settings (a remembered model that no longer loads falls back to
the default model, with a note on stderr). A ``--screenshot`` run always starts from the
arguments alone and leaves the settings untouched.
"""

from __future__ import annotations

import argparse
import sys

from app.main_window import run_app
from app.models import ModelLoadError, default_source, load_model
from app.settings import LabSettings, user_settings
from app.state import AppState
from core.sampling import SamplingError, sampling_threads

_DEFAULT_PERSONS = 1  # main.py's default for --persons


def _restore_session(args: argparse.Namespace, settings: LabSettings) -> bool:
    return (
        args.screenshot is None
        and args.action is None
        and args.persons == _DEFAULT_PERSONS
        and bool(settings.model_source)
    )


def launch(args: argparse.Namespace) -> int:
    """Open the window on the default model for ``args.persons`` (or the last session's).

    Torch keeps its default thread count (for the training panel); loading the model and
    interactive sampling run on one intra-op thread (`core.sampling.sampling_threads`):
    building a small model's layers on two threads of two busy cores takes seconds.
    """
    settings = LabSettings(None if args.screenshot is not None else user_settings())
    source, action = default_source(args.persons), args.action
    sampler = None
    if _restore_session(args, settings):
        try:
            with sampling_threads(1):
                sampler = load_model(settings.model_source)
            source = settings.model_source
            action = settings.action if settings.action in sampler.class_names else None
        except ModelLoadError as exc:
            print(f"note: last model not loaded, using the default: {exc}", file=sys.stderr)
    try:
        if sampler is None:
            with sampling_threads(1):
                sampler = load_model(source)
        action = action or sampler.class_names[0]
        sampler.action_index(action)  # fail early with the list of known actions
    except (ModelLoadError, SamplingError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    state = AppState()
    state.set_model(sampler, source)
    state.set_action(sampler.class_names[sampler.action_index(action)])
    return run_app(sys.argv[:1], screenshot=args.screenshot, state=state, settings=settings)
