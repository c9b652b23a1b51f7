"""Compiled programs reused from JAX's persistent cache (``jaxdem.driver.compile_cache``).

A run compiles its chunk once and again at each buffer growth (B1: 7-9 growths, ~9 s each on
2 cores); a later run that meets the same buffer sizes loads those programs instead.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import subprocess
import sys

import jax
import numpy as np

from jaxdem.driver import compile_cache
from jaxdem.driver.run import Simulation
from jaxdem.setup.build import build
from jaxdem.setup.scenario import load_scenario

TINY = os.path.join(os.path.dirname(__file__), "data", "tiny_box.toml")


def test_cache_folder_from_the_environment(tmp_path):
    assert compile_cache.cache_dir({"JAXDEM_COMPILE_CACHE": str(tmp_path)}) == str(tmp_path)
    for off in ("off", "0", "none", "OFF"):
        assert compile_cache.cache_dir({"JAXDEM_COMPILE_CACHE": off}) is None
    home = compile_cache.cache_dir({})
    assert home == os.path.join(os.path.expanduser("~"), ".cache", "jaxdem", "xla")


def test_enable_before_jax_is_imported_only_sets_jax_environment(tmp_path):
    """The console script turns the cache on before any command imports JAX; it must not
    import JAX itself (``jaxdem rsm`` never needs it), and a folder the user gave JAX wins."""
    code = ("import os, sys; from jaxdem import compile_cache as c; f = c.enable(); "
            "print(f, 'jax' in sys.modules, os.environ['JAX_COMPILATION_CACHE_DIR'])")
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=dict(env, JAXDEM_COMPILE_CACHE=str(tmp_path))).stdout.split()
    assert out == [str(tmp_path), "False", str(tmp_path)]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=dict(env, JAXDEM_COMPILE_CACHE=str(tmp_path),
                                  JAX_COMPILATION_CACHE_DIR="/elsewhere")).stdout.split()
    assert out == ["/elsewhere", "False", "/elsewhere"]



def test_use_replaces_the_folder_before_and_after_jax_is_imported(tmp_path):
    """A Dask worker takes the folder its driver names (``use``), over one it inherited;
    ``current`` reports it without importing JAX, and from jax.config once imported."""
    code = ("import sys; from jaxdem import compile_cache as c; a = c.use(sys.argv[1]); "
            "b = c.current(); j = 'jax' in sys.modules; import jax; c.use(sys.argv[2]); "
            "print(a, b, j, c.current(), jax.config.jax_compilation_cache_dir)")
    one, two = str(tmp_path / "one"), str(tmp_path / "two")
    out = subprocess.run([sys.executable, "-c", code, one, two], capture_output=True,
                         text=True, check=True,
                         env=dict(os.environ, JAX_COMPILATION_CACHE_DIR="/elsewhere")
                         ).stdout.split()
    assert out == [one, one, "False", two, two]

def _simulation(seed, capacities=None):
    scn = load_scenario(TINY, overrides={"seed": seed})
    members, seeds = scn.members(1)
    cfg = dataclasses.replace(scn.config, capacities=capacities) if capacities else scn.config
    model, body, info = build(scn.materials, scn.interactions, scn.walls, members, cfg,
                              seeds=seeds)
    return Simulation(model, body, info)


def test_a_run_with_the_same_buffer_sizes_loads_the_compiled_chunk(caplog):
    """Another packing of the scenario, with the buffer sizes the first run ended with, gets
    its chunk of steps from the persistent cache (the test suite turns it on), not from the
    compiler. JAX logs each hit with the program's name."""
    assert jax.config.jax_compilation_cache_dir
    first = _simulation(3)
    first.advance(10)
    caps = first.model.capacities
    with caplog.at_level(logging.DEBUG, logger="jax._src.compiler"):
        second = _simulation(4, caps)
        second.advance(10)
    hits = [r.args[0] for r in caplog.records
            if r.getMessage().startswith("Persistent compilation cache hit")]
    assert not np.array_equal(np.asarray(first.state.pos), np.asarray(second.state.pos))
    assert second.model.capacities == caps  # it did not grow: no new program was needed
    assert "jit_chunk" in hits
