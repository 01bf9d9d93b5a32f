"""The core of the units: plain, importable Python holding all the mathematics
(docs/architecture.md).

Importing it first checks that the host's Python can run the unit whose FMU bundles this copy
(:func:`hsvl1.host.check_import`; nothing is checked in the installed development package).
"""

from .host import check_import as _check_import

_check_import()
