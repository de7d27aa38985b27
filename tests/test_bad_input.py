"""Bad input everywhere a user can give it, property-based (hypothesis, bounded examples).

- scenario files: malformed TOML, wrong value types, out-of-range values and unknown keys for the real
  keys of `sims/input/scenario.py` -> `load_scenario` raises `ScenarioError` naming the key, never another
  exception; `--set` strings likewise;
- the command line: a few representative bad files and `--set`s -> `orthosim run` exits 2 with the key
  on stderr and no traceback;
- MJCF plugin configs of `orthosim.pneumatic`: random strings and numbers for a few keys -> the model
  compiles (and steps) or `ValueError`; the process never dies;
- CSV replay files of the wearer (`sims/input/wearer.py`): missing columns, NaN, non-monotonic time ->
  `ValueError` naming the problem; through `orthosim run` -> exit 2.

Examples per property are bounded (`max_examples` below) so the file runs in well under a minute.
"""

from __future__ import annotations

import atexit
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path
from xml.sax.saxutils import escape

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orthosim.sims.input.scenario import ScenarioError, builtin_names, load_scenario, parse_override, resolve

BOUNDED = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow],
                   derandomize=bool(os.environ.get("CI")))
BASE = "paper-fig4"  # a bench scenario: the schema below is the bench's

_TMP = Path(tempfile.mkdtemp(prefix="orthosim-bad-input-"))
atexit.register(shutil.rmtree, _TMP, ignore_errors=True)


def scenario_file(text: str | bytes, name: str = "bad.toml") -> Path:
    path = _TMP / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8", "surrogatepass"))
    return path


def toml_literal(value) -> str:
    """A TOML literal for a Python value (what `--set KEY=VALUE` takes)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        out = ['"']
        for ch in value:
            if ch in '"\\':
                out.append("\\" + ch)
            elif ord(ch) < 0x20 or ord(ch) == 0x7F:
                out.append(f"\\u{ord(ch):04x}")
            else:
                out.append(ch)
        return "".join(out) + '"'
    if isinstance(value, list):
        return "[" + ", ".join(toml_literal(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{toml_literal(str(k))} = {toml_literal(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


def expect_error_naming(key: str, overrides=(), name=BASE) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        load_scenario(name, list(overrides))
    assert key in str(info.value), str(info.value)
    return info.value


def load_or_scenario_error(name, overrides=()):
    """Either a Scenario or a ScenarioError; any other exception fails the test."""
    try:
        return load_scenario(name, list(overrides))
    except ScenarioError as exc:
        assert str(exc).strip()
        return exc


# ----------------------------------------------------------------------------------------------------
# The schema of the bench scenario keys (sims/input/scenario.py), from paper-fig4's values

NUMBER_KEYS = [  # dotted key, (lo, hi, lo_open, hi_open) of the allowed range, in paper-fig4's context
    ("duration_s", (0, 3600, True, False)),
    ("settle_s", (0, 60, False, False)),
    ("control_rate_hz", (10, 1e6, False, False)),
    ("reference.force.amplitude_n", (0, 100, False, False)),
    ("reference.force.offset_n", (-100, 100, False, False)),
    ("reference.force.frequency_hz", (0, 1000, True, True)),
    ("reference.stiffness.mean_n_per_mm", (0, 100, True, False)),
    ("reference.stiffness.amplitude_n_per_mm", (0, 1.1, False, True)),
    ("reference.stiffness.frequency_hz", (0, 1000, True, True)),
    ("load.position_m", (-1, 1, False, False)),
    ("physics.timestep_s", (1e-7, 1e-2, False, False)),
    ("metrics.transient_s", (0, 3.0, False, True)),
    ("sensors.pressure_noise_pa", (0, math.inf, False, False)),
    ("sensors.position_quantum_m", (0, math.inf, False, False)),
    ("plant.bore", (0, math.inf, True, False)),
    ("plant.valve_tau", (0, math.inf, True, False)),
]
FREE_NUMBER_KEYS = ["controller.lambda_1_s", "controller.phi_1_pa", "plant.supply_pressure"]
THRESHOLD_KEYS = ["checks.force_rms_error_pct", "checks.peak_force_n"]
INT_KEYS = [("seed", (0, 2**63 - 1, False, False))]
CHOICE_KEYS = {
    "reference.force.kind": ("sine", "chirp", "steps"),
    "load.mode": ("hold", "sine"),
    "controller.type": ("backstepping", "smc", "pi"),
    "orthosis.mode": ("active", "off"),
    "physics.integrator": ("Euler", "RK4", "implicit", "implicitfast"),
    "sensors.estimator": None,  # a string; the valid names are SensorConfig's
}
STRING_KEYS = ["name", "description", "model"]
TABLES = ["", "reference", "reference.force", "reference.stiffness", "load", "physics", "controller",
          "sensors", "orthosis", "plant", "metrics", "checks"]

finite = st.floats(allow_nan=False, allow_infinity=False)
not_a_number = st.one_of(st.text(max_size=12), st.booleans(), st.lists(st.integers(-5, 5), max_size=3),
                         st.dictionaries(st.sampled_from(["a", "b"]), st.integers(0, 3), min_size=1, max_size=2))
not_a_string = st.one_of(st.integers(-10**6, 10**6), finite, st.booleans(), st.lists(st.integers(0, 3), max_size=2),
                         st.dictionaries(st.sampled_from(["a", "b"]), st.integers(0, 3), min_size=1, max_size=2))


def outside(lo, hi, lo_open, hi_open):
    """Numbers outside [lo, hi] (or the open ends), plus NaN and ±inf."""
    below = (st.floats(max_value=lo, exclude_max=not lo_open, allow_nan=False, allow_infinity=False)
             if math.isfinite(lo) else st.nothing())
    above = (st.floats(min_value=hi, exclude_min=not hi_open, allow_nan=False, allow_infinity=False)
             if math.isfinite(hi) else st.nothing())
    return st.one_of(below, above, st.sampled_from([math.nan, math.inf, -math.inf]))


# ----------------------------------------------------------------------------------------------------
# Scenario values: wrong types, out of range (through --set, i.e. load_scenario's overrides)


@BOUNDED
@given(key=st.sampled_from([k for k, _ in NUMBER_KEYS] + FREE_NUMBER_KEYS), value=not_a_number)
def test_wrong_type_for_a_number_key_names_it(key, value):
    expect_error_naming(key, [f"{key}={toml_literal(value)}"])


@BOUNDED
@given(key=st.sampled_from(THRESHOLD_KEYS),
       value=st.one_of(finite, st.booleans(), st.lists(finite, max_size=2), st.text(max_size=12).filter(
           lambda s: not re.fullmatch(r"\s*(<=|>=|<|>|≤|≥)\s*\S+\s*", s))))
def test_a_check_that_is_not_a_threshold_string_names_the_key(key, value):
    expect_error_naming(key, [f"{key}={toml_literal(value)}"])


@BOUNDED
@given(key=st.sampled_from([k for k, _ in INT_KEYS]), value=st.one_of(not_a_number, st.floats()))
def test_wrong_type_for_an_integer_key_names_it(key, value):
    expect_error_naming(key, [f"{key}={toml_literal(value)}"])


@BOUNDED
@given(key=st.sampled_from(STRING_KEYS + list(CHOICE_KEYS)), value=not_a_string)
def test_wrong_type_for_a_string_key_names_it(key, value):
    expect_error_naming(key, [f"{key}={toml_literal(value)}"])


@BOUNDED
@given(data=st.data(), key=st.sampled_from([k for k, v in CHOICE_KEYS.items() if v]))
def test_unknown_choice_names_the_key_and_the_choices(data, key):
    allowed = CHOICE_KEYS[key]
    value = data.draw(st.text(min_size=1, max_size=12).filter(lambda s: s not in allowed))
    exc = expect_error_naming(key, [f"{key}={toml_literal(value)}"])
    assert allowed[0] in str(exc)


@BOUNDED
@given(data=st.data(), entry=st.sampled_from(NUMBER_KEYS))
def test_out_of_range_value_names_the_key(data, entry):
    key, bounds = entry
    expect_error_naming(key, [f"{key}={toml_literal(data.draw(outside(*bounds)))}"])


@BOUNDED
@given(entry=st.sampled_from(INT_KEYS), data=st.data())
def test_out_of_range_integer_names_the_key(entry, data):
    key, (lo, hi, _, _) = entry
    value = data.draw(st.one_of(st.integers(max_value=lo - 1), st.integers(min_value=hi + 1, max_value=2**64)))
    expect_error_naming(key, [f"{key}={value}"])


@BOUNDED
@given(table=st.sampled_from(TABLES), name=st.from_regex(r"[a-z][a-z0-9_]{0,10}", fullmatch=True),
       value=st.one_of(st.integers(-3, 3), st.text(max_size=5)))
def test_unknown_key_names_it(table, name, value):
    key = f"{table}.x_{name}" if table else f"x_{name}"  # "x_" names no key of any table
    exc = expect_error_naming(key, [f"{key}={toml_literal(value)}"])
    assert "unknown key" in str(exc)


@BOUNDED
@given(text=st.text(max_size=40))
def test_any_set_string_is_a_scenario_or_a_scenario_error(text):
    load_or_scenario_error(BASE, [text])


@BOUNDED
@given(key=st.sampled_from([k for k, _ in NUMBER_KEYS] + STRING_KEYS + list(CHOICE_KEYS) + TABLES[1:]),
       raw=st.text(max_size=20))
def test_set_of_a_real_key_to_any_text_is_a_scenario_or_names_the_key(key, raw):
    result = load_or_scenario_error(BASE, [f"{key}={raw}"])
    if isinstance(result, ScenarioError):
        assert key.split(".")[0] in str(result) or "--set" in str(result), str(result)


# ----------------------------------------------------------------------------------------------------
# Scenario files: malformed TOML and random documents, for every built-in scenario

MUTATION_CHARS = st.sampled_from(list('[]{}="\'.,#\n\\ -+0123456789aeEinf_') + ["\u00e9", "\x00", "\ufeff"])


@st.composite
def mutated(draw, text: str):
    """The text with 1-4 random edits: deleted slices, inserted characters, duplicated or dropped lines."""
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["delete", "insert", "dup_line", "drop_line"]))
        if op in ("delete", "insert"):
            i = draw(st.integers(0, len(text)))
            if op == "delete":
                text = text[:i] + text[i + draw(st.integers(1, 8)):]
            else:
                text = text[:i] + "".join(draw(st.lists(MUTATION_CHARS, min_size=1, max_size=4))) + text[i:]
        else:
            lines = text.split("\n")
            j = draw(st.integers(0, len(lines) - 1))
            lines[j:j + 1] = [lines[j], lines[j]] if op == "dup_line" else []
            text = "\n".join(lines)
    return text


@pytest.mark.parametrize("name", builtin_names())
@BOUNDED
@given(data=st.data())
def test_mutated_builtin_scenario_is_a_scenario_or_a_scenario_error(name, data):
    original = resolve(name).read_text()
    text = data.draw(mutated(original))
    path = scenario_file(text)
    result = load_or_scenario_error(path)
    try:
        tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        assert isinstance(result, ScenarioError) and "malformed TOML" in str(result), result


@BOUNDED
@given(text=st.one_of(st.text(max_size=80), st.binary(max_size=40)))
def test_random_file_is_a_scenario_error(text):
    result = load_or_scenario_error(scenario_file(text))
    assert isinstance(result, ScenarioError)  # no random text sets duration_s validly... or it names why
    assert str(result)


DOC_KEYS = st.sampled_from(["duration_s", "reference", "force", "kind", "load", "mode", "controller", "type",
                            "sensors", "plant", "bore", "checks", "metrics", "transient_s", "amplitude_n",
                            "frequency_hz", "stiffness", "orthosis", "physics", "seed"])
DOC_VALUES = st.recursive(st.one_of(st.integers(-5, 5), finite, st.booleans(), st.text(max_size=6)),
                          lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                  st.dictionaries(DOC_KEYS, inner, max_size=4)), max_leaves=12)


@BOUNDED
@given(doc=st.dictionaries(DOC_KEYS, DOC_VALUES, max_size=6))
def test_random_document_with_real_key_names_is_a_scenario_or_a_scenario_error(doc):
    text = "\n".join(f"{k} = {toml_literal(v)}" for k, v in doc.items())
    load_or_scenario_error(scenario_file(text))


def test_override_parser_examples():
    assert parse_override("a.b=1") == (["a", "b"], 1)
    assert parse_override("controller.type=smc") == (["controller", "type"], "smc")
    for bad in ("novalue", "=3", "a..b=1", ".a=1", "a b=1", "a[0]=1"):
        with pytest.raises(ScenarioError):
            parse_override(bad)


# ----------------------------------------------------------------------------------------------------
# The command line: exit status 2, the key on stderr, no traceback


def orthosim(*args, cwd):
    # SIGINT back to default so that a Ctrl-C of the test run reaches the child as usual
    return subprocess.run([sys.executable, "-m", "orthosim.sims.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=120, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


CLI_CASES = [  # (file text or None for paper-fig4, extra args, what stderr must name)
    ("duration_s = 1\n[reference.force\namplitude_n = 8\n", [], "malformed TOML"),
    ('duration_s = "long"\n', [], "duration_s"),
    ("duration_s = 1\n[reference.force]\namplitude_n = 8\nfrequency_hz = 5000.0\n", [], "reference.force.frequency_hz"),
    ("duration_s = 1\n[load]\nmode = 'hold'\nposition_mm = 3\n", [], "load.position_mm"),
    ("duration_s = 1\n[sensors]\npressure_noise_pa = -1\n", [], "sensors.pressure_noise_pa"),
    ("duration_s = 1\n[plant]\nbore = 'wide'\n", [], "plant.bore"),
    (b"duration_s = 1\n\xff\xfe\n", [], "UTF-8"),
    (None, ["--set", "reference.stiffness.amplitude_n_per_mm=5"], "reference.stiffness.amplitude_n_per_mm"),
    (None, ["--set", "checks.force_rms_error_pct_maximum=2"], "checks.force_rms_error_pct_maximum"),
    (None, ["--set", "checks.force_rms_error_pct_max=2"], 'checks.force_rms_error_pct = "<= 2"'),
    (None, ["--set", "seed=1.5"], "seed"),
]


@pytest.mark.parametrize(("text", "args", "named"), CLI_CASES)
def test_orthosim_run_bad_input_exits_2(tmp_path, text, args, named):
    if text is None:
        target = BASE
    else:
        target = str(tmp_path / "bad.toml")
        Path(target).write_bytes(text if isinstance(text, bytes) else text.encode())
    r = orthosim("run", target, "--no-rrd", "--out", str(tmp_path / "out"), *args, cwd=tmp_path)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert named in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1  # one message
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------------------------------
# MJCF plugin configs (orthosim.pneumatic): compile and step, or ValueError; never a crash


@pytest.fixture(scope="module", autouse=True)
def _mujoco_log_in_tmp():
    """MuJoCo appends every warning to MUJOCO_LOG.TXT in the working directory: keep it out of the repo."""
    old = os.getcwd()
    os.chdir(_TMP)
    yield
    os.chdir(old)


def plugin_value():
    number = st.one_of(st.floats(), st.integers(-10**9, 10**9), st.floats(min_value=1e-12, max_value=1e-2))
    as_text = number.map(lambda v: repr(v) if isinstance(v, float) else str(v))
    return st.one_of(
        as_text,
        st.lists(as_text, min_size=0, max_size=9).map(" ".join),
        st.text(alphabet=st.characters(blacklist_categories=("Cs", "Cc")), max_size=20),
        st.sampled_from(["", " ", "1e", "1e-3m", "0x10", "1,5", "--1", "+.5", ".5e-3", "1e400", "-0", "NaN", "Infinity"]),
    )


@BOUNDED
@given(key=st.sampled_from(["bore", "rod", "stroke", "supply_pressure", "gamma", "critical_ratio", "valve_tau",
                            "discharge_coeff", "dead_volume_a", "valve_area"]),
       value=plugin_value())
def test_any_plugin_config_value_compiles_or_raises_value_error(key, value):
    import mujoco
    from rigs import pneumatic_mjcf

    xml = pneumatic_mjcf({key: escape(value, {'"': "&quot;"})})
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        msg = str(exc)
        if key == "stroke" and "invalid limits in tendon" in msg:
            return  # the rig derives the tendon range from the stroke: MuJoCo rejects that range itself
        # names the key, or the key it conflicts with (a small bore against the default rod names both)
        assert "orthosim.pneumatic" in msg and "config '" in msg, msg
        return
    data = mujoco.MjData(model)
    data.ctrl[:] = [0.7, -0.7]
    mujoco.mj_step(model, data, nstep=20)  # an accepted value steps (warnings allowed, no crash)


# ----------------------------------------------------------------------------------------------------
# CSV replay files (sims/input/wearer.py)

from orthosim.sims.input.wearer import read_csv_columns  # noqa: E402


def csv_file(text: str, name: str = "replay.csv") -> Path:
    path = _TMP / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(("text", "named"), [
    ("time_s,angle_rad\n0,1\n1,2\n", "'torque_nm' missing"),
    ("torque_nm\n1\n2\n", "'time_s' missing"),
    ("", "no header"),
    ("time_s,torque_nm\n0,0.1\n0.5,nan\n1,0.2\n", "line 3, column 'torque_nm' = 'nan'"),
    ("time_s,torque_nm\n0,0.1\n0.5,\n1,0.2\n", "line 3, column 'torque_nm'"),
    ("time_s,torque_nm\n0,0.1\n0.5,abc\n", "line 3, column 'torque_nm' = 'abc'"),
    ("time_s,torque_nm\n0,0.1\n0.5,inf\n", "expected a finite number"),
    ("time_s,torque_nm\n0,0.1\n0.5\n", "line 3, column 'torque_nm' = '(missing)'"),
    ("time_s,torque_nm\n0,0.1\n0.5,0.2\n0.4,0.3\n", "line 4, column 'time_s'"),
    ("time_s,torque_nm\n0,0.1\n0,0.2\n", "strictly increasing"),
    ("time_s,torque_nm\n0,0.1\n", "at least 2 data rows"),
])
def test_csv_replay_errors_name_the_problem(text, named):
    with pytest.raises(ValueError) as info:
        read_csv_columns(csv_file(text), ("time_s", "torque_nm"))
    assert named in str(info.value), str(info.value)
    assert "replay.csv" in str(info.value)


def test_csv_replay_time_message_shows_plain_numbers():
    with pytest.raises(ValueError) as info:
        read_csv_columns(csv_file("time_s,torque_nm\n0,0.1\n0.5,0.2\n0.4,0.3\n"), ("time_s", "torque_nm"))
    assert "np.float64" not in str(info.value)


cell = st.one_of(st.sampled_from(["0", "1.5", "-2e-3", "nan", "inf", "", " ", "x", "1,2", '"3"', "#"]),
                 st.floats().map(repr), st.text(alphabet="0123456789.-e", max_size=6))


@BOUNDED
@given(header=st.lists(st.sampled_from(["time_s", "torque_nm", "angle_rad", "t", ""]), min_size=0, max_size=3),
       rows=st.lists(st.lists(cell, min_size=0, max_size=4), max_size=6),
       comment=st.booleans())
def test_any_csv_reads_or_raises_value_error(header, rows, comment):
    text = ("# a comment\n" if comment else "") + ",".join(header) + "\n" + "\n".join(",".join(r) for r in rows)
    try:
        data = read_csv_columns(csv_file(text), ("time_s", "torque_nm"))
    except ValueError as exc:
        assert "replay.csv" in str(exc)
        return
    t = data["time_s"]
    assert len(t) >= 2 and all(b > a for a, b in zip(t, t[1:]))
    assert all(math.isfinite(v) for v in data["torque_nm"])


REPLAY_SCENARIO = """model = "forearm_orthosis"
duration_s = 1.0
[{table}]
kind = "replay"
path = "bad.csv"
column = "{column}"
[metrics]
lock_on_s = 0.5
"""


@pytest.mark.parametrize(("table", "column", "csv_text", "named"), [
    ("tremor", "torque_nm", "time_s,torque_nm\n0,0.1\n0.5,nan\n3,0.2\n", "column 'torque_nm' = 'nan'"),
    ("tremor", "torque_nm", "time_s,angle_rad\n0,0.1\n3,0.2\n", "'torque_nm' missing"),
    ("voluntary", "angle_rad", "time_s,angle_rad\n0,0.1\n0.5,0.2\n0.4,0.2\n3,0\n", "strictly increasing"),
    ("voluntary", "angle_rad", "time_s,angle\n0,0.1\n3,0\n", "'angle_rad' missing"),
])
def test_orthosim_run_with_a_bad_replay_csv_exits_2(tmp_path, table, column, csv_text, named):
    (tmp_path / "bad.csv").write_text(csv_text)
    (tmp_path / "replay.toml").write_text(REPLAY_SCENARIO.format(table=table, column=column))
    r = orthosim("run", "replay.toml", "--no-rrd", "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert named in r.stderr and "bad.csv" in r.stderr and "Traceback" not in r.stderr, r.stderr


# ----------------------------------------------------------------------------------------------------
# `orthosim check` suite files (sims/workflows/check.py): a Suite or a SuiteError naming the field


@BOUNDED
@given(data=st.data())
def test_mutated_builtin_suite_is_a_suite_or_a_suite_error(data):
    from orthosim.sims.workflows.check import SUITE_DIR, SuiteError, load_suite

    text = data.draw(mutated((SUITE_DIR / "quick.toml").read_text()))
    try:
        load_suite(scenario_file(text, "suite.toml"))
    except SuiteError as exc:
        assert str(exc).strip()


@BOUNDED
@given(thresholds=st.dictionaries(
           st.one_of(st.sampled_from(["force_rms_error_pct", "bode.0.amplitude_db", "run.seed", "stable"]),
                     st.text(max_size=10)),
           st.one_of(st.text(max_size=10), st.lists(st.text(max_size=6), max_size=3), st.integers(), st.booleans()),
           max_size=3),
       extra=st.dictionaries(st.sampled_from(["name", "set", "duration_s", "scenario_checks", "x_unknown"]),
                             st.one_of(st.text(max_size=8), st.integers(-2, 5), st.booleans(),
                                       st.lists(st.text(max_size=8), max_size=2)), max_size=2))
def test_random_case_is_a_suite_or_a_suite_error_naming_the_case(thresholds, extra):
    from orthosim.sims.workflows.check import SuiteError, load_suite

    case = {"scenario": "paper-fig4", **extra, "thresholds": thresholds}
    text = "[[case]]\n" + "\n".join(f"{toml_literal(k)} = {toml_literal(v)}" for k, v in case.items())
    try:
        load_suite(scenario_file(text, "suite.toml"))
    except SuiteError as exc:
        assert "case[0]" in str(exc), str(exc)
