"""Where the project's checkout is: the folder holding ``components/``, ``build/`` and ``results/``.

Those folders exist only in a checkout of the repository (an installed package carries the code
and its package data, read with :mod:`importlib.resources`, not them), so every path into them goes
through :func:`checkout_root`; it lives here because the lowest package that needs it, this one,
must not import ``cosim``.
"""

from __future__ import annotations

import os
from pathlib import Path

import unitdecl

#: Environment variable naming the checkout explicitly.
ENV = "HSVL1_CHECKOUT"


class CheckoutNotFound(FileNotFoundError):
    """No checkout of the project was found; the message says where it was looked for."""


def is_checkout(path: Path) -> bool:
    """Whether ``path`` is a checkout's root (``pyproject.toml``, ``components/unitdecl``)."""
    return (path / "pyproject.toml").is_file() and (path / "components" / "unitdecl").is_dir()


def checkout_root() -> Path:
    """The root of the project's checkout.

    ``$HSVL1_CHECKOUT`` if set, else the checkout this package was imported from (the editable
    install the project uses), else the working directory or the nearest parent of it that is a
    checkout: the package's own location answers wherever the code is the checkout's, and the
    working directory answers for a package installed elsewhere and run inside a checkout.

    Raises
    ------
    CheckoutNotFound
        If ``$HSVL1_CHECKOUT`` is not a checkout, or none of the others is.
    """
    given = os.environ.get(ENV)
    if given:
        if is_checkout(Path(given)):
            return Path(given).resolve()
        raise CheckoutNotFound(f"{ENV}={given}: not a checkout of the project (no pyproject.toml "
                               "and components/unitdecl there)")
    package = Path(next(iter(unitdecl.__path__))).resolve().parents[1]
    cwd = Path.cwd().resolve()
    for candidate in (package, cwd, *cwd.parents):
        if is_checkout(candidate):
            return candidate
    raise CheckoutNotFound(f"no checkout of the project at {package} or at {cwd} or above it "
                           f"(components/, build/ and results/ exist only in one); run inside a "
                           f"checkout or set {ENV}")
