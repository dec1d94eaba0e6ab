import dataclasses
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from dcs_gcs import spec as spec_module
from dcs_gcs.errors import SpecError
from dcs_gcs.spec import MissionSpec


def test_default_round_trip(tmp_path):
    spec = MissionSpec()
    path = tmp_path / "spec.toml"
    spec.save(path)
    assert MissionSpec.load(path) == spec


def test_vehicle_limits_round_trip(tmp_path):
    spec = MissionSpec()
    # unset until fitted to a flow (the double gyre's defaults, see dcs_gcs.flow.defaults)
    assert (spec.trajectory.a_max, spec.trajectory.rest_at_ends) == (None, True)
    spec.trajectory.a_max, spec.trajectory.rest_at_ends = 3.5, False
    path = tmp_path / "spec.toml"
    spec.save(path)
    assert "a_max = 3.5" in path.read_text() and "rest_at_ends = false" in path.read_text()
    back = MissionSpec.load(path)
    assert (back.trajectory.a_max, back.trajectory.rest_at_ends) == (3.5, False)
    path.write_text("[trajectory]\na_max = 4\nrest_at_ends = true\n")
    spec = MissionSpec.load(path)
    assert spec.trajectory.a_max == 4.0 and isinstance(spec.trajectory.a_max, float)


def test_partial_file_keeps_defaults(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text('name = "lake"\n[planner]\nm = 3\n[geo]\nlat = 10\n')
    spec = MissionSpec.load(path)
    assert spec.name == "lake" and spec.planner.m == 3 and spec.geo.lat == 10.0
    assert spec.trajectory.v_max == MissionSpec().trajectory.v_max


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("[planner]\nm = 'five'\n", "planner.m: expected an integer"),
        ("[planner]\nm = 0\n", "planner.m must be an integer from 1 to 20"),
        ("[planner]\nmethod = 'magic'\n", "planner.method must be one of"),
        ("[planner]\nmm = 3\n", "planner.mm: unknown key"),
        ("[bogus]\n", "unknown key 'bogus'"),
        ("[trajectory]\nstart = [1.0]\n", "trajectory.start must be [x, y]"),
        ("[trajectory]\nv_max = -1\n", "trajectory.v_max must be a number > 0"),
        ("[trajectory]\nweights = [0, 0, 0]\n", "trajectory.weights"),
        ("[trajectory]\na_max = 0\n", "trajectory.a_max must be a number > 0, got 0.0"),
        ("[trajectory]\nv_max = 5e-324\n", "trajectory.v_max = 4.94066e-324 is 4.94e-323 m/s"),
        ("[trajectory]\na_max = 1e-9\n", "less than any vehicle's 1e-06 m/s^2"),
        ("[trajectory]\na_max = -2.0\n", "trajectory.a_max must be a number > 0"),
        ("[trajectory]\na_max = inf\n", "trajectory.a_max: expected a finite number"),
        ("[trajectory]\na_max = 'fast'\n", "trajectory.a_max: expected a number"),
        ("[trajectory]\nrest_at_ends = 1\n", "trajectory.rest_at_ends: expected true or false"),
        ("[geo]\nlat = 123\n", "not a valid lat/lon"),
        ("[mission]\nautopilot = 'inav'\n", "mission.autopilot must be one of"),
        ("[planner]\nkeep_out = [[1, 0, 0, 1]]\n", "planner.keep_out[0]"),
        ("[planner\nm = 3\n", "not valid TOML"),
        ('[flow]\nsource = "f.nc"\ndepth = -1\n', "flow.depth must be metres below the surface"),
        ('[flow]\nsource = "f.nc"\ndepth_method = "cubic"\n', "flow.depth_method must be one of"),
        ('[flow]\nsource = "f.nc"\ntime = ["2016-02-03", "2016-02-01"]\n', "flow.time must be"),
        ('[flow]\nsource = "f.nc"\ntime = ["yesterday", "now"]\n', "flow.time must be"),
        ('[flow]\nsource = "f.nc"\ntime = [1, 2]\n', "flow.time: expected a list of strings"),
        ('[flow]\nsource = "f.nc"\nbbox = [0, 1, 50, 40]\n', "flow.bbox must be [lon0, lon1"),
        ('[flow]\nsource = "f.nc"\nvelocity = ["u"]\n', "flow.velocity must be two variable"),
        ('[flow]\nsource = "f.nc"\nload = "later"\n', "flow.load must be one of"),
        ("[flow]\ndepth = 10\n", "flow.depth applies to flow files only"),
        ('[geo]\ncrs = "+proj=nonsense"\n', "geo.crs is not a projection pyproj knows"),
        (
            "[planner]\nc2 = 0\nordering = 'shuffle'\n",
            "planner.c2 must be an integer from 1 to 100 (or 0",
        ),
        ("[planner]\nc2 = -1\n", "planner.c2 must be an integer from 1 to 100 (or 0 with ordering"),
        ("[planner]\nmax_iterations = -5\n", "planner.max_iterations must be an integer >= 0"),
        ("[planner]\nmax_iterations = 2.5\n", "planner.max_iterations: expected an integer"),
        (
            "[planner]\nmax_seconds_per_order = nan\n",
            "planner.max_seconds_per_order: expected a finite",
        ),
        ("[planner]\nmax_seconds_per_order = -1\n", "planner.max_seconds_per_order must be"),
        ("[planner]\nkeep_out_margin = -1\n", "planner.keep_out_margin must be a number from 0"),
    ],
)
def test_bad_specs_name_file_and_key(tmp_path, text, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SpecError) as info:
        MissionSpec.load(path)
    assert fragment in str(info.value)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(SpecError, match="no such file"):
        MissionSpec.load(tmp_path / "nope.toml")


def test_double_gyre_overrides():
    spec = MissionSpec.from_dict({"flow": {"source": "double-gyre", "epsilon": 0.1}})
    assert spec.flow.double_gyre_params() == {"epsilon": 0.1}


def test_types_come_from_the_field_hints(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text("[flow]\nA = 1\n[trajectory]\nt0 = 2\nstart = [0, 1]\n")
    spec = MissionSpec.load(path)  # float hints: integers read as numbers
    assert spec.flow.A == 1.0 and isinstance(spec.flow.A, float)
    assert spec.trajectory.t0 == 2.0 and isinstance(spec.trajectory.t0, float)
    assert all(isinstance(v, float) for v in spec.trajectory.start)
    path.write_text("[flow]\nA = 'strong'\n")  # a None default, a float | None hint
    with pytest.raises(SpecError, match=r"flow\.A: expected a number, got 'strong'"):
        MissionSpec.load(path)
    path.write_text("[planner]\nkeep_out = [1, 2, 3, 4]\n")
    with pytest.raises(SpecError, match=r"planner\.keep_out: expected a list of lists of numbers"):
        MissionSpec.load(path)


@pytest.mark.parametrize(
    ("section", "key", "value", "message"),
    [
        ("planner", "m", 2.5, "planner.m must be an integer from 1 to 20, got 2.5"),
        ("planner", "seed", "7", "planner.seed must be an integer from 0 to 2**63 - 1, got '7'"),
        ("flow", "A", "x", "flow.A must be a number with 1e-06 <= |A| <= 1e+06, got 'x'"),
        ("trajectory", "weights", [1, "x", 1], "trajectory.weights must be [a1, a2, a3]"),
        ("trajectory", "rest_at_ends", 1, "trajectory.rest_at_ends must be true or false"),
        ("planner", "keep_out", [[0, 1, 0, 1], [1, 1, 0, 1]], "planner.keep_out[1] must be"),
        ("mission", "spacing", 0, "mission.spacing must be a number from 0.5 to 100000 m, got 0"),
    ],
)
def test_validate_checks_each_field_set_in_code(section, key, value, message):
    """The CLI and the TUI set fields directly: validate checks the type and the rule."""
    spec = MissionSpec()
    setattr(getattr(spec, section), key, value)
    with pytest.raises(SpecError) as info:
        spec.validate("here")
    assert str(info.value).startswith("here: ") and message in str(info.value)


def test_flow_file_keys_round_trip(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text(
        '[flow]\nsource = "roms_his.nc"\ndepth = 10\ndepth_method = "interpolate"\n'
        'time = ["2016-02-01", "2016-02-03"]\nbbox = [-70.5, -69.5, 39.5, 40.5]\n'
        'velocity_units = "cm/s"\nvelocity = ["u", "v"]\nload = "lazy"\n'
    )
    spec = MissionSpec.load(path)
    f = spec.flow
    assert f.depth == 10.0 and isinstance(f.depth, float)
    assert f.time == ["2016-02-01", "2016-02-03"] and f.bbox == [-70.5, -69.5, 39.5, 40.5]
    assert f.file_options() == {
        "depth": 10.0,
        "depth_method": "interpolate",
        "time": ("2016-02-01", "2016-02-03"),
        "bbox": (-70.5, -69.5, 39.5, 40.5),
        "velocity_units": "cm/s",
        "velocity": ("u", "v"),
        "load": "lazy",
    }
    spec.save(tmp_path / "again.toml")
    assert MissionSpec.load(tmp_path / "again.toml") == spec


def test_search_only_and_the_caps(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text("[planner]\nc2 = 0\nmax_seconds_per_order = 20\nmax_iterations = 0\n")
    p = MissionSpec.load(path).planner
    assert (p.c2, p.ordering, p.max_seconds_per_order, p.max_iterations) == (0, "search", 20.0, 0)


def test_the_keep_out_margin_defaults_to_twice_the_acceptance_radius(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text("[mission]\nacceptance_radius = 3\n")
    spec = MissionSpec.load(path)
    assert spec.planner.keep_out_margin is None and spec.keep_out_margin() == 6.0
    path.write_text("[planner]\nkeep_out_margin = 0\n[mission]\nacceptance_radius = 3\n")
    assert MissionSpec.load(path).keep_out_margin() == 0.0  # the path may touch the boxes


# --------------------------------------------------------------------------- properties
#: Values of any TOML type, NaN, infinities and huge integers among them.
TOML_VALUES = st.recursive(
    st.booleans()
    | st.integers()
    | st.floats()
    | st.text(max_size=6)
    | st.sampled_from([0, 1, -1, 2**63, 10**30, 1e-300, 1e308, 20, 21, 200]),
    lambda inner: (
        st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=3), inner, max_size=2)
    ),
    max_leaves=12,
)
KEYS = [
    (section, f.name)
    for section, kind in spec_module._SECTIONS.items()
    for f in dataclasses.fields(kind)
]


@st.composite
def spec_tables(draw):
    """A spec table: the defaults with a few keys set to arbitrary values (and sometimes an
    unknown key)."""
    data = MissionSpec().to_dict()
    for section, key in draw(st.lists(st.sampled_from(KEYS), min_size=1, max_size=4)):
        data[section][key] = draw(TOML_VALUES)
    if draw(st.booleans()) and draw(st.booleans()):
        data[draw(st.sampled_from(["planner", "geo", "bogus"]))] = draw(TOML_VALUES)
    return data


def _finite_everywhere(value) -> bool:
    if isinstance(value, float):
        return math.isfinite(value) and abs(value) <= spec_module.MAX_MAGNITUDE
    if isinstance(value, list):
        return all(_finite_everywhere(v) for v in value)
    return True


@given(spec_tables())
def test_any_table_is_a_valid_spec_or_an_error_naming_the_key(data):
    try:
        spec = MissionSpec.from_dict(data, where="s.toml")
    except SpecError as exc:
        text = str(exc)
        assert text.startswith("s.toml: ") and "\n" not in text and len(text) < 400
        assert any(f"{s}.{k}" in text or f"{s}: " in text for s, k in KEYS) or "unknown key" in text
        return
    for section, key in KEYS:  # what validates has the hint's type, finite, within its rule
        value = getattr(getattr(spec, section), key)
        assert _finite_everywhere(value), (section, key, value)
    p, t = spec.planner, spec.trajectory
    assert 1 <= p.m <= spec_module.LIMITS["m"] and (p.m + 1) * t.nodes <= 200
    assert p.c2 <= spec_module.LIMITS["c2"] and p.seed >= 0 and len(t.weights) == 3


@given(st.binary(max_size=300))
def test_any_bytes_are_a_spec_or_an_error(tmp_path_factory, raw):
    path = tmp_path_factory.getbasetemp() / "any.toml"
    path.write_bytes(raw)
    try:
        MissionSpec.load(path)
    except SpecError as exc:
        assert str(exc).startswith(f"{path}: ") and "\n" not in str(exc)


@given(spec_tables())
def test_a_valid_spec_survives_save_and_load(tmp_path_factory, data):
    try:
        spec = MissionSpec.from_dict(data)
    except SpecError:
        return
    path = tmp_path_factory.getbasetemp() / "round.toml"
    spec.save(path)
    assert MissionSpec.load(path) == spec


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("[planner]\nseed = -1\n", "planner.seed must be an integer from 0 to 2**63 - 1, got -1"),
        ("[trajectory]\nt0 = nan\n", "trajectory.t0: expected a finite number"),
        ("[flow]\nomega = 0.0\n", "flow.omega must be a number > 0 and <= 100"),
        ("[flow]\nomega = 1e12\n", "flow.omega must be a number > 0 and <= 100"),
        ("[flow]\nA = 0.0\n", "flow.A must be a number with 1e-06 <= |A| <= 1e+06, got 0.0"),
        ("[flow]\nepsilon = 1e12\n", "flow.epsilon must be a number from -10 to 10"),
        ("[planner]\nnoise = 1e-320\n", "planner.noise must be 0 (1 % of the flow's RMS speed)"),
        ("[trajectory]\nv_max = 1e12\n", "v_max = 1e+12 is 1e+13 m/s with the geo frame's"),
        ("[trajectory]\na_max = 20\n[geo]\ntime_scale = 0.01\n", "is 2e+07 m/s^2 with the"),
        ("[trajectory]\nnodes = 100000\n", "trajectory.nodes must be an integer from 2 to 40"),
        ("[planner]\nc2 = 1000000000\n", "planner.c2 must be an integer from 1 to 100"),
        ("[trajectory]\nv_max = inf\n", "trajectory.v_max: expected a finite number"),
        ("[mission]\nacceptance_radius = inf\n", "mission.acceptance_radius: expected a finite"),
        ("[mission]\nspacing = 0.001\n", "mission.spacing must be a number from 0.5 to 100000 m"),
        ("[planner]\nm = 20\n[trajectory]\nnodes = 10\n", "(m + 1) * nodes must be at most 200"),
        ("[trajectory]\nweights = [[1.0], 1000.0, 1.0]\n", "trajectory.weights: expected a list"),
        ("[planner]\nkeep_out = [0.5, 0.7, 0.2, 0.4]\n", "planner.keep_out: expected a list of"),
        ("[planner]\nkeep_out = [" + "[0, 1, 0, 1], " * 21 + "]\n", "at most 20 items, got 21"),
        ("[geo]\nlength_scale = 1e-300\n", "geo.length_scale must be a number from 0.001"),
        ('name = "a\\u0000b"\n', "name: expected a string of at most 4096 characters without"),
        ("[planner]\nseed = " + "9" * 5000 + "\n", "not valid TOML (Exceeds the limit"),
        ("x = " + "[" * 3000 + "]" * 3000 + "\n", "not valid TOML (nested too deeply)"),
        ("[planner]\nm = 3\nm = 4\n", "not valid TOML (Cannot overwrite a value"),
        ("[planner]\nbogus" + "x" * 100 + " = 1\n", "planner.'bogusxxxx"),
    ],
)
def test_values_that_once_failed_deep_inside_are_refused_by_name(tmp_path, text, fragment):
    """The issue's hand-found spec values (each crashed or hung the planner), refused when
    read, with the file and the key."""
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SpecError) as info:
        MissionSpec.load(path)
    assert str(info.value).startswith(f"{path}: ") and fragment in str(info.value)
    assert len(str(info.value)) < 300


def test_a_spec_file_larger_than_a_megabyte_is_refused(tmp_path):
    path = tmp_path / "big.toml"
    path.write_text("# " + "x" * spec_module.MAX_FILE_BYTES)
    with pytest.raises(SpecError, match="larger than 1024 KiB"):
        MissionSpec.load(path)


def test_a_command_line_names_a_spec_or_a_flow(tmp_path, monkeypatch):
    """``SPEC.toml|FLOW``: built-in names, flow files and globs are flows (with the
    defaults); a .toml or any other existing file is a spec; a missing name that is not a
    .toml is a flow, so the flow loader says what is wrong with it."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mission").write_text("[planner]\nm = 4\n")  # a spec without the suffix
    for text in ("double-gyre", "ocean.nc", "f.NPZ", "hycom_*.nc", "nothere"):
        assert spec_module.names_flow(text), text
        spec = MissionSpec.for_source(text)
        assert spec.flow.source == text and spec.planner.m == MissionSpec().planner.m
    for text in ("nothere.toml", "mission"):
        assert not spec_module.names_flow(text), text
    assert MissionSpec.for_source("mission").planner.m == 4
    with pytest.raises(SpecError, match=r"nothere\.toml: no such file"):
        MissionSpec.for_source("nothere.toml")


def test_a_spec_s_relative_flow_file_is_found_beside_it(tmp_path, monkeypatch):
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "flow.npz").write_bytes(b"")
    (tmp_path / "data" / "m.toml").write_text('[flow]\nsource = "flow.npz"\n')
    monkeypatch.chdir(tmp_path)
    assert MissionSpec.for_source("data/m.toml").flow.source == "data/flow.npz"
    (tmp_path / "flow.npz").write_bytes(b"")  # one in the working directory comes first
    assert MissionSpec.for_source("data/m.toml").flow.source == "flow.npz"
