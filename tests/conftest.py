"""Session-wide test configuration.

The test process loads PythonFMU units through fmpy and exits normally (no fast exit): the units
register their native finalizer to run before the C++ static destructors
(``hsvl1/fmi_exit.py``), so a regression of PythonFMU 0.7.0's exit-time use-after-free shows as an
abnormal exit status of pytest itself, besides the dedicated checks in
``tests/interop/test_exit_isolation.py``.
"""
