"""The ``jaxdem`` console script.

The command line is thin: each package contributes its own subcommands through an
``add_commands(subparsers)`` function in the module listed below, so packages never edit
this file to add a command, and heavy imports (JAX, jax-md) happen only when a command runs.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from . import compile_cache

# Modules that contribute subcommands; each defines ``add_commands(subparsers)``.
COMMAND_MODULES = (
    "jaxdem.commands",
    "experiments.commands",
    "calibration.commands",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxdem",
        description="GPU-first, differentiable DEM in JAX and the calibration toolkit around it.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as err:
            if err.name != name:  # a real missing dependency, not an absent plug-in
                raise
            continue
        module.add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    compile_cache.enable()  # compiled programs kept on disk for the next run (its docstring)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
