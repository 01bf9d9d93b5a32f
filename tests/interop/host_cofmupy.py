"""Run the system in cofmupy (a script for cofmupy's own environment; imports nothing of the
project).

Usage::

    <cofmupy env>/bin/python tests/interop/host_cofmupy.py CONFIG.json --t-end 20 --out result.npz

``CONFIG.json`` is a plain cofmupy configuration (``fmus``, ``connections``, ``cosim_method``) as
:func:`host_envs.cofmupy_config` builds it from the SSD. cofmupy's ``Coordinator`` sets every input
to 0, initializes each FMU, and steps the FMUs in the order of its connection graph (the reference
generator, then the feedback loop) without passing any initial output to an input; its results label
the values after the step from ``t_j`` with ``t_j``. The saved ``.npz`` uses the convention of
``interop_engines.py``: ``time`` is ``t_k = k h`` (``k = 1 .. n``) and each ``Component.variable``
array holds the value after the step that ends at ``t_k``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np


def main(argv: list[str] | None = None) -> int:
    """Command line entry point; exit status 0 when the run completed."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config")
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--step", type=float, default=0.01)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    from cofmupy import Coordinator

    with open(args.config, encoding="utf-8") as f:
        config = json.load(f)
    coordinator = Coordinator()
    coordinator.start(conf_path=config)
    n = int(round(args.t_end / args.step))
    for _ in range(n):
        coordinator.do_step(args.step)
    results = coordinator.get_results()
    out = {"time": np.arange(1, n + 1) * args.step}
    for key, values in results.items():
        if isinstance(key, tuple):
            out[f"{key[0]}.{key[1]}"] = np.asarray(values[:n], dtype=float)
    np.savez(args.out, **out)
    print(f"cofmupy: {n} steps, {len(out) - 1} signals")
    return 0


if __name__ == "__main__":
    sys.stdout.flush()
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    # PythonFMU 0.7.0 can abort at process exit (docs/hosts.md, "What a host needs"); the results
    # are written, so leave without running the C teardown.
    os._exit(code)
