"""Unit declarations of the component set: every unit declared once, in its own folder.

A *unit* is a folder ``components/<Model>/`` holding a ``unit.toml`` (its declaration, parsed and
validated by :mod:`unitdecl.declaration`), its PythonFMU slave script and its generated
``README.md``. Nothing else in the project keeps a list of the units: the build
(``build_fmus.py``), the cross-check tool (``components/make_crosscheck.py``) and the tests call
:func:`discover_units`.

Modules
-------
:mod:`unitdecl.declaration`
    ``unit.toml`` parsing, validation and discovery.
:mod:`unitdecl.fmu_stage`
    Everything that shapes an FMU: source hash, staging under per-build names, the ``pythonfmu
    build`` command line and the vendor annotation written into ``modelDescription.xml``.
:mod:`unitdecl.checks`
    Checks of a built FMU against its core block (the SSD checks, which read the SSD with the
    master's reader, are the build's: ``build_fmus.check_ssd``).
:mod:`unitdecl.readme`
    The generated unit ``README.md``.
:mod:`unitdecl.checkout`
    :func:`~unitdecl.checkout.checkout_root`: where the checkout (``components/``, ``build/``,
    ``results/``) is, for every path into it (the master's too).
"""

from .declaration import (
                          TIMINGS,
                          UnitDecl,
                          UnitDeclError,
                          components_dir,
                          discover_units,
                          load_unit,
                          unit_by_name,
)

__all__ = ["TIMINGS", "UnitDecl", "UnitDeclError", "components_dir", "discover_units",
           "load_unit", "unit_by_name"]
