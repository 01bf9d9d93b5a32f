"""Simulate an fmucontainer FMU with fmpy and save comparable arrays (a script, one run per
process).

Usage::

    python tests/interop/host_fmucontainer.py CONTAINER.fmu --t-end 20 --out result.npz

The container (built by fmu-manipulation-toolbox's ``fmucontainer`` from the shipped
``build/HypersonicL1.ssp``) exposes every connected output of its embedded FMUs as a local
variable ``<component in lower case>.<variable>``; all of them are recorded with
``fmpy.simulate_fmu`` at the communication step. The embedded PythonFMU units run inside this
interpreter, so it must have numpy and scipy (the project's ``.venv`` has them). The saved ``.npz``
follows ``interop_engines.py``: ``time`` is ``t_k = k h`` (``k = 1 .. n``) and each array (named as
in the container) holds the value after the step that ends at ``t_k``; fmpy's row ``k`` is exactly
that (row 0 is the initialized state).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np


def main(argv: list[str] | None = None) -> int:
    """Command line entry point; exit status 0 when the run completed."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fmu")
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--step", type=float, default=0.01)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    import fmpy

    md = fmpy.read_model_description(args.fmu)
    names = [v.name for v in md.modelVariables if v.causality in ("local", "output")]
    messages: list[str] = []

    def logger(*a: object) -> None:
        text = a[-1]
        messages.append(text.decode(errors="replace") if isinstance(text, bytes) else str(text))

    res = fmpy.simulate_fmu(args.fmu, stop_time=args.t_end, step_size=args.step,
                            output_interval=args.step, output=names, logger=logger)
    n = int(round(args.t_end / args.step))
    if len(res) < n + 1:
        raise RuntimeError(f"the container returned {len(res)} rows, expected {n + 1}")
    out = {"time": np.arange(1, n + 1) * args.step}
    for name in names:
        out[name] = np.asarray(res[name][1:n + 1], dtype=float)
    np.savez(args.out, **out)
    print(f"fmucontainer: {n} steps, {len(names)} signals")
    for m in messages:
        print("LOG", m)
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    # PythonFMU 0.7.0 can abort at process exit (docs/hosts.md, "What a host needs"); the results
    # are written, so leave without running the C teardown.
    os._exit(code)
