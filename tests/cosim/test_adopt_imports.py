"""The batch adopts the modules its run children imported (cosim.runner.isolation.adopt), and only
from the files the children imported them from."""

from __future__ import annotations

import importlib.util
import sys

from cosim.runner import isolation

NAME = "xml.dom.pulldom"   # a module of the standard library nothing here imports


def test_a_module_is_adopted_only_from_the_file_the_child_used(monkeypatch):
    monkeypatch.delitem(sys.modules, NAME, raising=False)
    found = importlib.util.find_spec(NAME)
    assert found is not None and found.origin
    isolation.adopt([(NAME, "/elsewhere/xml/dom/pulldom.py"),
                     ("hsvl1_no_such_module", "/tmp/hsvl1_no_such_module.py")])
    assert NAME not in sys.modules and "hsvl1_no_such_module" not in sys.modules
    isolation.adopt([(NAME, found.origin)])
    assert NAME in sys.modules
