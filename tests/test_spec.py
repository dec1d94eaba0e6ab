import pytest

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
        ("[planner]\nm = 0\n", "planner.m must be an integer >= 1"),
        ("[planner]\nmethod = 'magic'\n", "planner.method must be one of"),
        ("[planner]\nmm = 3\n", "planner.mm: unknown key"),
        ("[bogus]\n", "unknown key 'bogus'"),
        ("[trajectory]\nstart = [1.0]\n", "trajectory.start must be [x, y]"),
        ("[trajectory]\nv_max = -1\n", "trajectory.v_max must be a number > 0"),
        ("[trajectory]\nweights = [0, 0, 0]\n", "trajectory.weights"),
        ("[trajectory]\na_max = 0\n", "trajectory.a_max must be a number > 0, got 0.0"),
        ("[trajectory]\na_max = -2.0\n", "trajectory.a_max must be a number > 0"),
        ("[trajectory]\na_max = inf\n", "trajectory.a_max must be a number > 0, got inf"),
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
        ("[planner]\nc2 = 0\nordering = 'shuffle'\n", "planner.c2 must be an integer >= 1"),
        ("[planner]\nc2 = -1\n", "planner.c2 must be an integer >= 1 (or 0 with ordering"),
        ("[planner]\nmax_iterations = -5\n", "planner.max_iterations must be an integer >= 0"),
        ("[planner]\nmax_iterations = 2.5\n", "planner.max_iterations: expected an integer"),
        ("[planner]\nmax_seconds_per_order = nan\n", "planner.max_seconds_per_order must be"),
        ("[planner]\nmax_seconds_per_order = -1\n", "planner.max_seconds_per_order must be"),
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
        ("planner", "m", 2.5, "planner.m must be an integer >= 1, got 2.5"),
        ("planner", "seed", "7", "planner.seed must be an integer, got '7'"),
        ("flow", "A", "x", "flow.A must be a number, got 'x'"),
        ("trajectory", "weights", [1, "x", 1], "trajectory.weights must be [a1, a2, a3]"),
        ("trajectory", "rest_at_ends", 1, "trajectory.rest_at_ends must be true or false"),
        ("planner", "keep_out", [[0, 1, 0, 1], [1, 1, 0, 1]], "planner.keep_out[1] must be"),
        ("mission", "spacing", 0, "mission.spacing must be a number > 0, got 0"),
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
