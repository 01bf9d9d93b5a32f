"""Progress bars of the runners (tqdm on stderr)."""

from __future__ import annotations

import sys
from typing import Any


def progress_bar(enabled: bool, **kw: Any) -> Any:
    """A tqdm bar on stderr (``enabled`` false: a disabled one)."""
    from tqdm import tqdm  # lazy: only a run with a progress bar pays for tqdm's import

    return tqdm(disable=not enabled, file=sys.stderr, dynamic_ncols=True, **kw)
