"""The cached host environments of :mod:`host_envs`: reuse, rebuild on a changed pin, failures.

Offline: the requirements used here (``--no-index pip``, already in every new venv, or a name that
cannot exist) never reach a package index.
"""

from __future__ import annotations

import host_envs
import pytest


def test_reused_rebuilt_on_a_changed_pin_and_failures_reported(tmp_path, monkeypatch):
    envs = tmp_path / "host-envs"
    monkeypatch.setattr(host_envs, "HOST_ENVS", envs)
    monkeypatch.setattr(host_envs, "REQUIREMENTS", {"h": ("--no-index", "pip")})
    bin_dir = host_envs.ensure_env("h")
    assert (bin_dir / "python").exists() and bin_dir == envs / "h" / "bin"
    sentinel = envs / "h" / "sentinel"
    sentinel.write_text("kept")
    assert host_envs.ensure_env("h") == bin_dir and sentinel.exists()       # reused as it is
    monkeypatch.setitem(host_envs.REQUIREMENTS, "h", ("--no-index", "hsvl1-no-such-pkg==0"))
    with pytest.raises(host_envs.HostEnvError, match=r"pip install .*hsvl1-no-such-pkg==0 .*"
                                                     r"failed \(exit [1-9]"):
        host_envs.ensure_env("h")
    assert not sentinel.exists()                          # the changed pin rebuilt it
    assert not (envs / "h" / host_envs.MARKER).exists()   # and a failed install is not "ready"


def test_unknown_environment_name():
    with pytest.raises(KeyError):
        host_envs.ensure_env("no-such-host")
