"""Session-wide test configuration.

The test process loads PythonFMU units through fmpy; PythonFMU 0.7.0 can abort such a process at
exit, after everything has run (a use-after-free in its static destructors, see
``hsvl1/fmi_host.py``). The session therefore ends with :func:`hsvl1.fmi_host.exit_without_teardown`
carrying pytest's own exit status, so that the status CI sees is the tests' verdict.
"""

from __future__ import annotations

import pytest

_STATUS: dict[str, int] = {}


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    _STATUS["exit"] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config: pytest.Config) -> None:
    if "exit" in _STATUS and not hasattr(config, "workerinput"):
        from hsvl1.fmi_host import exit_without_teardown

        exit_without_teardown(_STATUS["exit"])
