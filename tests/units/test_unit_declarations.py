"""Unit declarations (``components/<Model>/unit.toml``, :mod:`unitdecl.declaration`): discovery,
validation and every refusal (one line naming the file and the key)."""

from __future__ import annotations

import ast
import re
from dataclasses import replace
from pathlib import Path

import pytest

from unitdecl import TIMINGS, UnitDeclError, discover_units, load_unit
from unitdecl.declaration import components_dir

ROOT = Path(__file__).resolve().parents[2]

GOOD = '''model = "Thing"
core = "hsvl1.reference:ReferenceGenerator"
script = "slave_thing.py"
timing = "sampled"
variable_step = false
summary = "A thing."
equations = ["eq. 1"]
'''


def _unit(tmp_path: Path, text: str = GOOD, name: str = "Thing", script: bool = True) -> Path:
    d = tmp_path / name
    d.mkdir()
    (d / "unit.toml").write_text(text)
    if script:
        (d / "slave_thing.py").write_text("")
    return d


def test_discovery_finds_every_unit_folder_and_nothing_else():
    """Every folder of components/ that is not a Python package is a declared unit."""
    units = discover_units()
    assert components_dir() == ROOT / "components"
    folders = sorted(d.name for d in components_dir().iterdir()
                     if d.is_dir() and not (d / "__init__.py").exists()
                     and d.name != "__pycache__" and not d.name.endswith(".egg-info"))
    assert [u.model for u in units] == folders
    assert "hsvl1" not in folders and "unitdecl" not in folders and len(folders) >= 6
    assert all(u.timing in TIMINGS for u in units)


@pytest.mark.parametrize("unit", discover_units(), ids=lambda u: u.model)
def test_declaration_matches_core_and_slave_script(unit):
    """core names a Block whose MODEL_NAME is the model; the slave script defines that class."""
    block = unit.block_class()
    assert getattr(block, "MODEL_NAME", unit.model) == unit.model
    assert block.INPUTS is not None and block.OUTPUTS
    tree = ast.parse(unit.script_path.read_text())
    assert unit.model in [n.name for n in tree.body if isinstance(n, ast.ClassDef)]
    assert unit.summary and unit.equations


def test_the_vehicle_is_the_only_continuous_unit_of_the_system():
    """Timing as declared: in HypersonicL1 the vehicle integrates, the controllers and the
    reference generator sample."""
    from build_fmus import ssd_models

    system = ssd_models(ROOT / "components" / "HypersonicL1.ssd")
    timing = {u.model: u.timing for u in discover_units() if u.model in system}
    assert sorted(timing) == system and len(system) == 6
    assert timing.pop("HypersonicVehicle") == "continuous"
    assert set(timing.values()) == {"sampled"}


def test_a_valid_declaration_is_read(tmp_path):
    u = load_unit(_unit(tmp_path))
    assert (u.model, u.timing, u.variable_step, u.equations) == ("Thing", "sampled", False,
                                                                 ("eq. 1",))
    assert u.core_module == "hsvl1.reference" and u.core_class == "ReferenceGenerator"
    assert (u.crosscheck_stop_time, u.crosscheck_amplitude) == (5.0, 1e-3)
    assert u.block_class().__name__ == "ReferenceGenerator"


def test_discovery_skips_folders_without_declaration(tmp_path):
    _unit(tmp_path)
    (tmp_path / "helpers").mkdir()
    (tmp_path / "notes.ssd").write_text("")
    assert [u.model for u in discover_units(tmp_path)] == ["Thing"]


def test_no_unit_at_all_is_refused(tmp_path):
    with pytest.raises(UnitDeclError, match=r"no unit folders"):
        discover_units(tmp_path)


BAD = [
    ("missing file", None, r"no such unit declaration"),
    ("invalid toml", "model = ", r"not valid TOML"),
    ("missing key", GOOD.replace('timing = "sampled"\n', ""), r"missing key 'timing'"),
    ("unknown key", GOOD + 'colour = "red"\n', r"unknown key\(s\) 'colour'"),
    ("wrong type", GOOD.replace("variable_step = false", 'variable_step = "no"'),
     r"key 'variable_step' must be a boolean"),
    ("number for string", GOOD.replace('summary = "A thing."', "summary = 3"),
     r"key 'summary' must be a string"),
    ("empty equations", GOOD.replace('equations = ["eq. 1"]', "equations = []"),
     r"key 'equations' must be an array of strings"),
    ("model not folder", GOOD.replace('model = "Thing"', 'model = "Other"'),
     r"key 'model' is 'Other' but the folder is 'Thing'"),
    ("bad core", GOOD.replace("hsvl1.reference:ReferenceGenerator", "ReferenceGenerator"),
     r"key 'core' must be 'package.module:Class'"),
    ("bad timing", GOOD.replace('timing = "sampled"', 'timing = "hybrid"'),
     r"key 'timing' must be one of sampled, continuous, got 'hybrid'"),
    ("script path", GOOD.replace('"slave_thing.py"', '"../slave_thing.py"'),
     r"key 'script' must be a .py file name"),
    ("script missing", GOOD.replace('"slave_thing.py"', '"other.py"'),
     r"key 'script': .*other.py does not exist"),
    ("crosscheck key", GOOD + "[crosscheck]\nhorizon = 2\n",
     r"unknown key\(s\) 'horizon' in \[crosscheck\]"),
    ("crosscheck sign", GOOD + "[crosscheck]\nstop_time = -1\n",
     r"key 'crosscheck.stop_time' must be > 0"),
    ("crosscheck type", GOOD + "[crosscheck]\namplitude = true\n",
     r"key 'crosscheck.amplitude' must be a number"),
    ("section key", GOOD + '[[sections]]\ntitle = "T"\nbody = "x"\n',
     r"sections\[0\] must be a table with the non-empty strings 'title' and 'text' only"),
    ("section empty", GOOD + '[[sections]]\ntitle = "T"\ntext = " "\n',
     r"sections\[0\] must be a table"),
    ("sections not tables", GOOD + 'sections = ["x"]\n', r"sections\[0\] must be a table"),
    # the schema's type checks, exact (strict TOML types: no bool for a number or vice versa)
    ("number for core", GOOD.replace('"hsvl1.reference:ReferenceGenerator"', "3"),
     r"^\S+: key 'core' must be a string, got 3$"),
    ("integer for boolean", GOOD.replace("variable_step = false", "variable_step = 0"),
     r"^\S+: key 'variable_step' must be a boolean \(true/false\), got 0$"),
    ("string for number", GOOD + '[crosscheck]\nstop_time = "5"\n',
     r"^\S+: key 'crosscheck.stop_time' must be a number, got '5'$"),
    ("crosscheck not a table", GOOD + "crosscheck = 3\n",
     r"^\S+: key 'crosscheck' must be a table, got 3$"),
    ("blank equation", GOOD.replace('equations = ["eq. 1"]', 'equations = ["eq. 1", " "]'),
     r"^\S+: key 'equations' must be an array of strings \(non-empty\), got \['eq. 1', ' '\]$"),
    ("two unknown keys", GOOD + 'colour = "red"\nage = 3\n',
     r"^\S+: unknown key\(s\) 'age', 'colour' \(allowed: model, core, script, timing, "
     r"variable_step, summary, equations, crosscheck, host, sections\)$"),
    ("missing summary", GOOD.replace('summary = "A thing."\n', ""),
     r"^\S+: missing key 'summary'$"),
]


def test_readme_sections_are_read_and_rendered(tmp_path):
    from unitdecl.readme import readme_text
    u = load_unit(_unit(tmp_path, GOOD + '[[sections]]\ntitle = "Extra"\ntext = "Body S1."\n'))
    assert u.sections == (("Extra", "Body S1."),)
    text = readme_text(u)
    assert "\n## Extra\n\nBody S1.\n" in text
    assert text.index("## Extra") < text.index("## FMI behaviour")


@pytest.mark.parametrize("case,text,message", BAD, ids=[b[0] for b in BAD])
def test_bad_declaration_is_refused_naming_file_and_key(tmp_path, case, text, message):
    d = tmp_path / "Thing"
    if text is None:
        d.mkdir()
    else:
        _unit(tmp_path, text)
    with pytest.raises(UnitDeclError) as err:
        load_unit(d)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(str(d / "unit.toml") + ": "), msg
    assert re.search(message, msg), msg


def test_unimportable_core_is_refused_on_use(tmp_path):
    u = load_unit(_unit(tmp_path))
    for core, why in (("hsvl1.nosuchmodule:X", "cannot import hsvl1.nosuchmodule"),
                      ("hsvl1.reference:NoSuchBlock", "hsvl1.reference has no NoSuchBlock")):
        with pytest.raises(UnitDeclError, match=re.escape(why)):
            replace(u, core=core).block_class()


def test_build_refuses_a_bad_declaration_with_one_line(tmp_path, monkeypatch, capsys):
    """build_fmus.py: an invalid unit.toml gives exit 2 and one line naming the file and key."""
    import build_fmus

    _unit(tmp_path, GOOD.replace('timing = "sampled"', 'timing = "fast"'))
    monkeypatch.setattr(build_fmus, "COMPONENTS", tmp_path)
    assert build_fmus.main(["--no-ssp"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Thing/unit.toml" in err and "'timing'" in err, err
    assert "Traceback" not in err


def test_build_refuses_an_unknown_model_name(capsys):
    import build_fmus

    assert build_fmus.main(["--only", "NoSuchUnit"]) == 2
    err = capsys.readouterr().err
    assert "unknown model name(s) NoSuchUnit" in err and "L1Pitch" in err


def test_no_hand_list_of_the_unit_names_in_the_build_and_tools():
    """The build, the cross-check tool and the test helpers name no unit (they discover them)."""
    names = [u.model for u in discover_units()]
    files = [ROOT / "build_fmus.py", ROOT / "components" / "make_crosscheck.py",
             ROOT / "tests" / "interop" / "interop_common.py",
             *sorted((ROOT / "components" / "unitdecl").glob("*.py"))]
    for f in files:
        code = "\n".join(line for line in f.read_text().splitlines()
                         if not line.lstrip().startswith("#"))
        tree = ast.parse(code)
        strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
                   and isinstance(n.value, str)}
        docs = {n.body[0].value.value for n in ast.walk(tree)
                if isinstance(n, ast.Module | ast.FunctionDef | ast.ClassDef) and n.body
                and isinstance(n.body[0], ast.Expr) and isinstance(n.body[0].value, ast.Constant)}
        hits = sorted(n for n in names for s in strings - docs if re.search(rf"\b{n}\b", s))
        assert not hits, f"{f.relative_to(ROOT)} names {hits}"
