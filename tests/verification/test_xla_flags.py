"""jaxdem.driver.xla_flags: the opt-in XLA:CPU flag, and when it leaves the environment alone."""

from __future__ import annotations

import os

import jaxdem.driver.xla_flags as xf


def test_flag_is_added_and_kept_with_the_users_flags(monkeypatch):
    monkeypatch.setattr(xf, "_version", lambda package: (0, 10))
    env = {"XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    assert xf.apply(env)
    assert env["XLA_FLAGS"].split() == ["--xla_force_host_platform_device_count=2", xf.YNN_FLAG]
    assert xf.apply(env) and env["XLA_FLAGS"].count("ynn") == 1  # idempotent


def test_users_own_setting_opt_out_and_old_jaxlib_are_respected(monkeypatch):
    monkeypatch.setattr(xf, "_version", lambda package: (0, 10))
    own = {"XLA_FLAGS": "--xla_cpu_experimental_ynn_fusion_type=+reduce"}
    assert not xf.apply(own) and own["XLA_FLAGS"].endswith("+reduce")
    opted_out = {"JAXDEM_KEEP_XLA_FLAGS": "1"}
    assert not xf.apply(opted_out) and "XLA_FLAGS" not in opted_out
    monkeypatch.setattr(xf, "_version", lambda package: (0, 9))
    old = {}
    assert not xf.apply(old) and "XLA_FLAGS" not in old


def test_import_applies_it_only_on_request(monkeypatch):
    """Off by default (sharded-twin equality); JAXDEM_FAST_CPU=1 asks for it at import."""
    monkeypatch.setattr(xf, "_version", lambda package: (0, 10))
    assert not xf.apply_if_requested({})
    env = {"JAXDEM_FAST_CPU": "1"}
    assert xf.apply_if_requested(env) and env["XLA_FLAGS"] == xf.YNN_FLAG
    if os.environ.get("JAXDEM_FAST_CPU") != "1":  # this suite runs with XLA's defaults
        assert "ynn" not in os.environ.get("XLA_FLAGS", "")
