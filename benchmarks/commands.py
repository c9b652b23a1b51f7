"""``jaxdem bench CASE ...``: run a benchmark module of this package (registered as a
``jaxdem.commands`` entry point)."""

from __future__ import annotations

import argparse


def _bench(args) -> int:
    import importlib

    mod = importlib.import_module(f"benchmarks.{args.case}")
    return int(mod.main(args.rest) or 0)


def add_commands(sub: argparse._SubParsersAction) -> None:
    b = sub.add_parser("bench", help="run a benchmark (b1, throughput)")
    b.add_argument("case", choices=["b1", "throughput"])
    b.add_argument("rest", nargs=argparse.REMAINDER, help="arguments for the benchmark")
    b.set_defaults(func=_bench)
