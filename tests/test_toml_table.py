"""The one TOML validator (sims/input/toml_table.py): every file format reports bad input the same way."""

from __future__ import annotations

import pickle

import pytest

from orthosim.sims.workflows.check import SuiteError, load_suite
from orthosim.sims.input.toml_table import ScenarioError, Table, read_toml
from orthosim.sims.workflows.tune import TuningError, load_tuning


def _error(fn, *args) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        fn(*args)
    return info.value


@pytest.mark.parametrize(("kind", "value", "expected"), [
    ("float", "1", "a number"), ("float", float("inf"), "a finite number"), ("int", 1.5, "an integer"),
    ("int", True, "an integer"), ("str", 3, "a string"), ("bool", 1, "true or false"),
    ("floats", [1, "x"], "a number"), ("ints", 3, "a list of integers"), ("strs", ["a", 2], "a string"),
])
def test_a_wrong_type_names_the_key_the_value_and_the_type(kind, value, expected):
    exc = _error(Table({"t": {"k": value}}, "").sub("t").get, "k", kind)
    assert str(exc).startswith("t.k") and expected in str(exc)


def test_tables_unknown_keys_and_missing_keys():
    top = Table({"case": [{"a": 1}, {"b": 2}], "x": 3}, "")
    cases = top.tables("case", "an array of [[case]] tables")
    assert [c.path for c in cases] == ["case[0]", "case[1]"]
    assert str(_error(top.tables, "x", "an array of tables")) == "x = 3: expected an array of tables"
    msg = str(_error(cases[1].reject_unknown, ("a", "bb")))
    assert msg == "unknown key 'case[1].b'; did you mean 'case[1].bb'? (valid here: a, bb)"
    assert str(_error(cases[0].get, "z", "float")) == "case[0].z is missing: expected a number"
    assert str(_error(Table, 3, "t")) == "t = 3: expected a table"


def test_read_toml_names_what_the_file_was_given_as(tmp_path):
    (tmp_path / "bad.toml").write_text("a = [\n")
    assert "malformed TOML" in str(_error(read_toml, tmp_path / "bad.toml", "SUITE"))
    assert _error(read_toml, tmp_path / "none.toml", "--tuning").key == "--tuning"


@pytest.mark.parametrize(("load", "text", "cls", "message"), [
    (load_suite, "[[case]]\nscenario = 'paper-fig4'\nduration_s = true\n", SuiteError,
     "case[0].duration_s = true: expected a number"),
    (load_tuning, "[seeds]\ntune = [1, 2.5]\n", TuningError, "seeds.tune[1] = 2.5: expected an integer"),
    (load_tuning, "[optimizer]\npopulation = 3\n", TuningError,
     "optimizer.population = 3: expected an integer >= 5"),
    (load_tuning, "[penalty]\nunstable = 'x'\n", TuningError, 'penalty.unstable = "x": expected a number'),
    (load_tuning, "[weigths]\n", TuningError, "unknown key 'weigths'; did you mean 'weights'?"),
])
def test_suite_and_tuning_files_report_like_scenarios(tmp_path, load, text, cls, message):
    path = tmp_path / "f.toml"
    path.write_text(text)
    exc = _error(load, path)
    assert type(exc) is cls and str(exc).startswith(f"{path}: {message}"), str(exc)


def test_errors_cross_processes_whole():
    exc = TuningError("k", 3, "an integer >= 5").sourced("f.toml")
    back = pickle.loads(pickle.dumps(exc))
    assert type(back) is TuningError and str(back) == str(exc) == "f.toml: k = 3: expected an integer >= 5"
    assert (back.key, back.given, back.source) == ("k", 3, "f.toml")
