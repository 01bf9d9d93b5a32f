"""Hooks of the mutation run ``make mutation`` (mutmut 2; slow, by hand, not part of ``make test``).

mutmut changes one thing at a time in the modules the results depend on (the vehicle's actuator
path and state handling, the scenario processes, the eq. 28 metrics), runs the tests that cover
that module, and counts a mutant *killed* when they fail, *survived* when they pass. mutmut imports
this module (``PYTHONPATH=tests/mutation``) and calls :func:`pre_mutation` before each mutant:

* only the bodies of the functions that compute results are mutated: module- and class-level
  declarations (variable tables, defaults) and the functions in :data:`NOT_MUTATED` (parameter
  validation, refusal messages, the markdown tables) are skipped;
* a mutant that only changes the text of a string literal (mutmut writes ``XX`` into it: message
  and description texts) is skipped; the messages that matter are pinned by the fault tests;
* the test command is the selection in :data:`SELECTIONS` for the mutated file (the files that
  exist: the same hooks serve an older checkout), stopped at the first failure, without the
  hypothesis plugin (about 1.5 s of start-up per mutant, no test here uses it).

Last run (258 mutants run, 525 skipped; about 20 minutes on a loaded 2-core machine): 251 killed,
7 survived, all equivalent: the sample-array cache of ``_LazyNormalSequence`` (4: its start
shape, the staleness test, ``reshape(-2, ...)``), an annotation (``TrimPoint & None``, not
evaluated), the diagnostic factors read from the Python processes instead of their compiled twin
(the same values), and the sort rank of an unknown scenario (99 or 100). Before the tests of the
actuator path, the fault instants, the sampled timing, the trim, scenario V and the metrics'
end samples: 189 killed, 69 survived; with them, before the gaps found here were closed: 201
killed, 57 survived.
"""

from __future__ import annotations

import ast
import functools
import shlex
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: Modules mutated by ``make mutation`` (``--paths-to-mutate``).
MODULES = ("components/hsvl1/vehicle.py", "components/hsvl1/scenario_processes.py",
           "cosim/study/metrics.py")

#: Functions whose bodies are not mutated, per module (they decide no result).
NOT_MUTATED: dict[str, frozenset[str]] = {
    "components/hsvl1/vehicle.py": frozenset({"_entry_variable", "_refused"}),
    "components/hsvl1/scenario_processes.py": frozenset({"validate"}),
    "cosim/study/metrics.py": frozenset({"metrics_markdown", "_fmt", "_paper"}),
}

_VEHICLE = ("tests/core/test_actuator_path.py", "tests/core/test_vehicle_lifecycle.py",
            "tests/core/test_vehicle_block.py",
            "tests/core/test_trim_equilibrium.py", "tests/core/test_vehicle_model.py",
            "tests/core/test_start_and_state_refusals.py")
#: Tests run against a mutant of each module, cheapest first (``-x`` stops at the first failure).
SELECTIONS: dict[str, tuple[str, ...]] = {
    "components/hsvl1/vehicle.py": _VEHICLE,
    "components/hsvl1/scenario_processes.py": (
        "tests/core/test_scenario_processes.py",) + _VEHICLE + (
        "tests/core/test_rk4_kernel.py::test_compiled_processes_equal_the_python_callback",
        "tests/core/test_rk4_kernel.py::test_vehicle_block_with_compiled_processes_is_the_"
        "callback_path"),
    "cosim/study/metrics.py": ("tests/cosim/test_metrics.py", "tests/cosim/test_freshness.py",
                         "tests/cosim/test_scenario_V_pinned.py"),
}


def test_command(module: str) -> str:
    """The pytest command for a mutant of ``module`` (a path relative to the repository)."""
    tests = [t for t in SELECTIONS[module] if (ROOT / t.split("::")[0]).exists()]
    return (f"env PYTEST_DISABLE_PLUGIN_AUTOLOAD=1 {shlex.quote(sys.executable)} -m pytest -x -q "
            f"-p no:cacheprovider -m 'not slow' {' '.join(tests)}")


def all_tests_command() -> str:
    """Every selection in one command: mutmut's unmutated baseline run (its time also sets the
    per-mutant timeout, ten times the baseline)."""
    tests = sorted({t for sel in SELECTIONS.values() for t in sel
                    if (ROOT / t.split("::")[0]).exists()})
    return (f"env PYTEST_DISABLE_PLUGIN_AUTOLOAD=1 {shlex.quote(sys.executable)} -m pytest -x -q "
            f"-p no:cacheprovider -m 'not slow' {' '.join(tests)}")


def _string_only(context) -> bool:
    """Whether the mutant only writes ``XX`` into a string literal of its line."""
    from mutmut import Context, mutate

    mutated, _ = mutate(Context(source=context.source, mutation_id=context.mutation_id,
                                filename=context.filename))
    old, new = context.source.splitlines(), mutated.splitlines()
    i = context.mutation_id.line_number
    return len(old) == len(new) and new[i] != old[i] and new[i].replace("XX", "") == old[i]


@functools.cache
def _functions_by_line(module: str) -> dict[int, frozenset[str]]:
    """``{line number (1-based): names of the functions enclosing it}`` of ``module``."""
    tree = ast.parse((ROOT / module).read_text())
    lines: dict[int, set[str]] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            for n in range(node.lineno, node.end_lineno + 1):
                lines.setdefault(n, set()).add(node.name)
    return {n: frozenset(names) for n, names in lines.items()}


def mutated(module: str, line_index: int) -> bool:
    """Whether a mutant on line ``line_index`` (0-based) of ``module`` is run: inside a function
    not listed in :data:`NOT_MUTATED`."""
    names = _functions_by_line(module).get(line_index + 1)
    return bool(names) and not names & NOT_MUTATED.get(module, frozenset())


def pre_mutation(context) -> None:
    """mutmut's hook: skip declarations and text-only mutants, run the module's selection on the
    others."""
    module = Path(context.filename).resolve().relative_to(ROOT).as_posix()
    if not mutated(module, context.mutation_id.line_number) or _string_only(context):
        context.skip = True
        return
    context.config.test_command = test_command(module)


if __name__ == "__main__":  # for the Makefile: the modules, or the baseline command
    print(",".join(MODULES) if sys.argv[1:] == ["modules"] else all_tests_command())
