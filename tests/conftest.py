"""Test-wide strictness and shared settings.

* Everything runs on the CPU, with JAX's persistent compilation cache so that a second run of
  the suite on the same machine skips most compile time.
* NumPy floating-point errors raise; warnings are errors (see ``pyproject.toml``).
* Rank promotion raises, so a shape mistake in the kernels is an error, not a silent broadcast.
"""

from __future__ import annotations

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax
import numpy as np
import pytest

from jaxdem.driver import compile_cache

compile_cache.enable()  # $JAXDEM_COMPILE_CACHE, or ~/.cache/jaxdem/xla; "off" for none
jax.config.update("jax_numpy_rank_promotion", "raise")


@pytest.fixture(autouse=True)
def _numpy_strict():
    with np.errstate(divide="raise", over="raise", invalid="raise"):
        yield


@pytest.fixture
def forbid(monkeypatch):
    """``forbid(module, name)``: calling ``module.name`` fails the test, for checks that bad
    input is refused before any compute starts."""

    def patch(module, name: str) -> None:
        def refuse(*args, **kwargs):
            raise AssertionError(f"{module.__name__}.{name} ran before the input was checked")

        monkeypatch.setattr(module, name, refuse)

    return patch


@pytest.fixture
def x64():
    """Run one test in float64 (verification against analytic references)."""
    with jax.enable_x64(True):
        yield
