"""Jinja2 rendering of the study's Markdown reports from a computed context.

The reports (``design.md``, ``README.md``, ``montecarlo/summary.md``) are templates in
``cosim/study/templates/`` (package data, loaded with :class:`jinja2.PackageLoader`, so an
installed package finds them); the modules that write them compute a plain context (numbers,
rows, names) and :func:`render` fills the wording in. Numbers are formatted in the template by the
filters below, so a template line shows both the sentence and the precision of its numbers.

Filters
-------
``fmt(spec)``
    ``format(x, spec)``: ``{{ x | fmt(".4f") }}``.
``g4``
    4 significant digits without a negative zero (``"0"`` for ``-0``).
``matrix(precision)``
    :func:`numpy.array2string` of a matrix.
``eigenvalues``
    :func:`format_eigenvalues`: the text of each eigenvalue of a set.

Tests
-----
``finite``
    :func:`math.isfinite`: ``{{ x | fmt(".3g") if x is finite else "n/a" }}``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from functools import cache
from typing import Any

import jinja2
import numpy as np

__all__ = ["ZERO_REL", "environment", "format_eigenvalues", "g4", "macro", "render"]

#: Relative threshold below which a real or imaginary part of an eigenvalue prints as 0.
ZERO_REL = 1e-9


def g4(x: float) -> str:
    """4 significant digits, without a negative zero."""
    s = f"{x:.4g}"
    return "0" if s in ("-0", "0", "-0.0") else s


def format_eigenvalues(values: Iterable[complex]) -> list[str]:
    """Eigenvalues as text, sorted by decreasing real part (then decreasing imaginary part).

    A real or imaginary part whose magnitude is below :data:`ZERO_REL` times the largest magnitude
    of the set is set to 0 before sorting and printing (a numerically zero eigenvalue would
    otherwise print as noise, ``9.682e-16`` on one run and ``1.145e-15`` on the next).

    Parameters
    ----------
    values : iterable of complex

    Returns
    -------
    list of str
        ``"-0.231 + 20.14j"``, ``"-1.517"``, ``"0"``, ...
    """
    zs = [complex(z) for z in values]
    tol = ZERO_REL * max((abs(z) for z in zs), default=0.0)
    clean = [complex(0.0 if abs(z.real) <= tol else z.real, 0.0 if abs(z.imag) <= tol else z.imag)
             for z in zs]
    out = []
    for z in sorted(clean, key=lambda z: (-z.real, -z.imag)):
        if z.imag == 0.0:
            out.append(g4(z.real))
        else:
            out.append(f"{g4(z.real)} {'+' if z.imag > 0 else '-'} {g4(abs(z.imag))}j")
    return out


def _fmt(x: Any, spec: str) -> str:
    return format(x, spec)


def _matrix(a: Any, precision: int) -> str:
    return np.array2string(np.asarray(a), precision=precision)


@cache
def environment() -> jinja2.Environment:
    """The report templates' environment (one per process).

    ``StrictUndefined`` (a name missing from the context is an error, never an empty string),
    ``keep_trailing_newline``, and ``trim_blocks``/``lstrip_blocks`` so that a line holding only
    a block tag produces no output line.
    """
    env = jinja2.Environment(loader=jinja2.PackageLoader("cosim.study", "templates"),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=True, lstrip_blocks=True, autoescape=False)
    env.filters.update(fmt=_fmt, g4=g4, matrix=_matrix, eigenvalues=format_eigenvalues)
    env.tests["finite"] = math.isfinite
    return env


def render(template: str, context: dict[str, Any]) -> str:
    """The text of ``templates/<template>`` for ``context``.

    Parameters
    ----------
    template : str
        File name in ``cosim/study/templates/`` (``"design.md.j2"``).
    context : dict
        The template's variables.

    Returns
    -------
    str
    """
    return environment().get_template(template).render(context)


def macro(template: str, name: str) -> Callable[..., str]:
    """The macro ``name`` of ``templates/<template>`` as a function returning its text.

    The template must hold only macros (its body is rendered without a context).

    Parameters
    ----------
    template : str
        File name in ``cosim/study/templates/`` (``"losses.j2"``).
    name : str
        Name of the macro (``{% macro name(...) %}``).

    Returns
    -------
    callable
    """
    fn = getattr(environment().get_template(template).module, name)
    return lambda *args, **kwargs: str(fn(*args, **kwargs))
