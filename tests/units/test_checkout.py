"""Every path into the checkout (``components/``, ``build/``, ``results/``) goes through
:func:`unitdecl.checkout.checkout_root`: the package's own checkout, else the working directory or
a parent of it, ``$HSVL1_CHECKOUT`` first; a clear error outside any."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from unitdecl import checkout
from unitdecl.checkout import CheckoutNotFound, checkout_root

ROOT = Path(__file__).resolve().parents[2]


def test_the_editable_install_finds_its_own_checkout(tmp_path, monkeypatch):
    monkeypatch.delenv(checkout.ENV, raising=False)
    monkeypatch.chdir(tmp_path)  # not a checkout: the package's location answers
    assert checkout_root() == ROOT


def test_the_environment_variable_names_the_checkout(tmp_path, monkeypatch):
    monkeypatch.setenv(checkout.ENV, str(ROOT))
    assert checkout_root() == ROOT
    monkeypatch.setenv(checkout.ENV, str(tmp_path))
    with pytest.raises(CheckoutNotFound, match="HSVL1_CHECKOUT=.*not a checkout"):
        checkout_root()


def test_a_package_outside_a_checkout_looks_in_the_working_directory(tmp_path, monkeypatch):
    """As an installed (not editable) package: its location is no checkout; the working
    directory or a parent of it is used, and without one the error says what to do."""
    monkeypatch.delenv(checkout.ENV, raising=False)
    elsewhere = tmp_path / "site-packages" / "unitdecl"
    elsewhere.mkdir(parents=True)
    monkeypatch.setattr(checkout.unitdecl, "__path__", [str(elsewhere)])
    inside = ROOT / "components" / "hsvl1"
    monkeypatch.chdir(inside)
    assert checkout_root() == ROOT
    monkeypatch.chdir(tmp_path)
    with pytest.raises(CheckoutNotFound, match="run inside a checkout or set HSVL1_CHECKOUT"):
        checkout_root()


def test_no_module_derives_a_checkout_path_from_its_own_file():
    """``__file__`` arithmetic breaks in an installed package: none is left in the master or in
    the unit declarations (the FMU stage hashes its own source, which is no path into the
    checkout)."""
    out = subprocess.run(["git", "grep", "-n", "__file__", "--", "cosim/*.py",
                          "components/unitdecl/*.py"], cwd=ROOT, capture_output=True, text=True,
                         check=False)
    # the own file only: ``__file__`` as a name, not the attribute name read off another module
    # (``getattr(module, "__file__")``, cosim/runner/isolation.py's adopt)
    own = re.compile(r"(?<![\"'])\b__file__\b(?![\"'])")
    hits = [line for line in out.stdout.splitlines()
            if "read_bytes()" not in line and own.search(line.split(":", 2)[-1])]
    assert hits == [], "\n".join(hits)
