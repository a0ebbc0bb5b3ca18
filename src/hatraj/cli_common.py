"""What every ``hatraj`` subcommand shares: one error line, its params (a checkpoint's, or
the packaged defaults, with ``--params`` and ``-S`` over them), the planner it loads."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_params", "err", "load_planner", "resolve_args_params"]


def err(msg: str) -> None:
    print(f"hatraj: error: {msg}", file=sys.stderr)


def load_planner(args: argparse.Namespace):
    """``Planner.load`` of ``--checkpoint`` on ``--device``, its own params with
    ``--params`` and ``-S`` over them, or None after one clear error line (a params value
    names section.key; a bad checkpoint says so)."""
    from hatraj.core.config import ConfigError
    from hatraj.planner.planner import Planner

    try:
        return Planner.load(
            args.checkpoint, device=args.device, params=args.params, overrides=args.set
        )
    except ConfigError as exc:
        err(str(exc))
    except Exception as exc:  # unknown or unsafe checkpoint: one clear line
        err(f"cannot load checkpoint {args.checkpoint}: {exc}")
    return None


def resolve_args_params(args: argparse.Namespace):
    """The params of a command without a planner: ``--checkpoint``'s stored ones when it is
    given, else hatraj's packaged defaults; ``--params`` and ``-S`` over them. None after
    one clear error line."""
    from hatraj.core.config import ConfigError
    from hatraj.core.sources import checkpoint_params, resolve_params
    from hatraj.learning.ddpm import safe_load_checkpoint, stored_params

    try:
        if args.checkpoint is None:
            return resolve_params(None, args.params, args.set)
        if not Path(args.checkpoint).is_file():
            err(f"{args.checkpoint}: checkpoint not found")
            return None
        stored = stored_params(safe_load_checkpoint(args.checkpoint)["hyper_parameters"])
        return checkpoint_params(stored, args.checkpoint, args.params, args.set)
    except (ConfigError, ValueError, OSError) as exc:
        err(str(exc))
    return None


def add_params(p: argparse.ArgumentParser, what: str) -> None:
    """``--params`` and ``-S`` of a subcommand (``what``: where the base params come from)."""
    p.add_argument(
        "--params",
        default=None,
        help=f"a params file; the keys it names override {what} (default: none)",
    )
    p.add_argument(
        "-S",
        "--set",
        dest="set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one params key (a YAML value, as `dvc exp run -S` spells it)",
    )
