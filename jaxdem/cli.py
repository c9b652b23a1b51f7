"""The ``jaxdem`` console script.

The command line is thin: the engine's own subcommands, then those of every installed
package that names an ``add_commands(subparsers)`` function as a ``jaxdem.commands`` entry
point (``pyproject.toml``), so the engine names no package above it, and heavy imports (JAX,
jax-md) happen only when a command runs.
"""

from __future__ import annotations

import argparse
import sys

from jaxdem.driver import compile_cache

ENTRY_POINTS = "jaxdem.commands"


def command_registrars() -> list:
    """``add_commands`` functions: the engine's, then each entry point's, by name."""
    from importlib.metadata import entry_points

    from jaxdem import commands

    found = sorted(entry_points(group=ENTRY_POINTS), key=lambda e: e.name)
    return [commands.add_commands, *(e.load() for e in found)]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxdem",
        description="GPU-first, differentiable DEM in JAX and the calibration toolkit around it.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add_commands in command_registrars():
        add_commands(sub)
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
