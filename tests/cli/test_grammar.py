"""One CLI grammar: FLOW as ``--flow`` in every command (positionally too), ``--keep-out`` in
one form (the comma form read the same), every option's default in ``--help``, and with
``--json`` a failure as one JSON object on stdout for each class of exit code."""

from __future__ import annotations

import argparse
import importlib.util
import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from dcs_gcs.cli import build_parser, main
from dcs_gcs.cli.common import comma_boxes
from dcs_gcs.cli.planning import build_spec
from dcs_gcs.flow import DoubleGyre, save_npz

TESTS = Path(__file__).parents[1]
RUN = "import sys; from dcs_gcs.cli import main; sys.exit(main())"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> Path:
    """A small gridded flow file (20 x 10 cells, 101 snapshots)."""
    path = tmp_path_factory.mktemp("flow") / "small.npz"
    save_npz(path, DoubleGyre(nx=20, ny=10, t_end=10.0, dt=0.1))
    return path


# ------------------------------------------------------------------ FLOW
@pytest.mark.parametrize("command", ["modes", "waypoints"])
def test_flow_as_option_and_as_positional_are_the_same(capsys, small, command):
    code, by_option, _ = run(capsys, command, "--flow", small, "--json")
    assert code == 0
    code, by_position, _ = run(capsys, command, small, "--json")
    assert code == 0
    a, b = json.loads(by_option), json.loads(by_position)
    result = "waypoints" if command == "waypoints" else "energy"
    assert a["flow"] == b["flow"] == str(small) and a[result] == b[result]
    code, out, err = run(capsys, command, small, "--flow", "double-gyre")
    assert code == 2 and out == "" and "FLOW given twice" in err and err.count("\n") == 1


def _spec(*argv):
    return build_spec(build_parser().parse_args(["plan", *map(str, argv), "-o", "x"]))


def test_plan_takes_a_flow_positionally_or_by_option(tmp_path, small):
    assert _spec(small).flow.source == _spec("--flow", small).flow.source == str(small)
    assert _spec("multi-gyre").flow.source == "multi-gyre"
    spec_path = tmp_path / "m.toml"
    spec_path.write_text('[flow]\nsource = "small.npz"\n[planner]\nm = 3\n')
    (tmp_path / "small.npz").write_bytes(small.read_bytes())
    spec = _spec(spec_path)  # the spec's relative flow file, found beside the spec
    assert (spec.flow.source, spec.planner.m) == (str(tmp_path / "small.npz"), 3)
    spec = _spec(spec_path, "--flow", "multi-gyre")  # --flow replaces the spec's
    assert (spec.flow.source, spec.planner.m) == ("multi-gyre", 3)


def test_plan_refuses_a_flow_given_twice(capsys, tmp_path):
    code, _, err = run(capsys, "plan", "double-gyre", "--flow", "multi-gyre", "-o", tmp_path / "o")
    assert code == 2 and "FLOW given twice" in err and not (tmp_path / "o").exists()


# ------------------------------------------------------------------ --keep-out
def test_keep_out_in_one_form_the_comma_form_read_the_same():
    assert comma_boxes(["waypoints", "--keep-out", "0.5,0.7,0.2,0.4", "-m", "3"]) == [
        "waypoints", "--keep-out", "0.5", "0.7", "0.2", "0.4", "-m", "3",
    ]  # fmt: skip
    assert comma_boxes(["--keep-out=-1,0,-1,0"]) == ["--keep-out", "-1", "0", "-1", "0"]
    spaced = ["--keep-out", "0.5", "0.7", "0.2", "0.4"]
    assert comma_boxes(spaced) == spaced  # the documented form untouched
    assert comma_boxes(["--", "--keep-out", "1,2"]) == ["--", "--keep-out", "1,2"]
    assert comma_boxes(["--keep-out"]) == ["--keep-out"]  # argparse then says what is missing


def test_waypoints_and_plan_take_the_same_keep_out(capsys, small, tmp_path):
    box = ["--keep-out", "0.4", "1.2", "0.2", "0.8"]
    code, out, _ = run(capsys, "waypoints", "--flow", small, "-m", "3", *box, "--json")
    assert code == 0
    code, out_comma, _ = run(
        capsys, "waypoints", small, "-m", "3", "--keep-out=0.4,1.2,0.2,0.8", "--json"
    )
    assert code == 0
    points = json.loads(out)["waypoints"]
    assert json.loads(out_comma)["waypoints"] == points
    assert points and not any(0.4 <= x <= 1.2 and 0.2 <= y <= 0.8 for x, y in points)
    spec = build_spec(build_parser().parse_args(comma_boxes(["plan", *box, "-o", "x"])))
    assert spec.planner.keep_out == [[0.4, 1.2, 0.2, 0.8]]
    argv = comma_boxes(["plan", "--keep-out", "0.4,1.2,0.2,0.8", "-o", "x"])
    assert build_spec(build_parser().parse_args(argv)).planner.keep_out == [[0.4, 1.2, 0.2, 0.8]]


# ------------------------------------------------------------------ --help
def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


@pytest.mark.parametrize("command", sorted(_subparsers()))
def test_help_states_every_option_s_default(command):
    """Every option that takes a value says what it is when left out (or that it is
    required): ``--start``, ``--vmax``, ``--weights``, ``export --format``, ..."""
    parser = _subparsers()[command]
    missing = []
    for action in parser._actions:
        if not action.option_strings or action.nargs == 0 or action.help == argparse.SUPPRESS:
            continue  # positionals, flags, --help
        if action.required:
            continue
        if "default" not in (action.help or ""):
            missing.append(action.option_strings[-1])
    assert not missing, f"{command}: no default in the help of {missing}"


def test_plan_help_says_which_defaults_fit_the_flow(capsys):
    assert main(["plan", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split()).split("options:", 1)[1]
    for option in ("--start X Y", "--goal X Y", "--vmax VMAX", "--a-max A_MAX"):
        said = text.split(option, 1)[1].split(" --", 1)[0]
        assert "fitted to the flow" in said, (option, said)
    weights = text.split("--weights A1 A2 A3", 1)[1].split(" --", 1)[0]
    assert "else 1 1000 1" in weights
    assert main(["export", "--help"]) == 0
    export = " ".join(capsys.readouterr().out.split()).split("options:", 1)[1]
    said = export.split("--format", 1)[1].split(" --", 1)[0]
    assert ".waypoints" in said and "(default: both)" in said


# ------------------------------------------------------------------ --json failures
def _json_failure(out: str, err: str, code: int, command: str) -> dict:
    data = json.loads(out)  # one object, nothing else on stdout
    assert data == {"error": data["error"], "exit": code}
    assert err.count("\n") == 1 and err.startswith(f"dcs-gcs {command}: error: ")
    assert data["error"] in err and "Traceback" not in err
    return data


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["plan", "--vmax", "inf", "-o", "o"], "argument --vmax: "),  # the parser's
        (["plan", "--start", "5", "5", "-o", "o", "--no-figures"], "trajectory.start (5, 5)"),
        (["modes", "nothere.npz"], "nothere.npz: no such file"),
        (["upload", "p.json", "--connect", "bogus://x"], "'bogus://x' is not a connection URL"),
    ],
)
def test_json_bad_input_exit_2(capsys, tmp_path, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, *argv, "--json")
    assert code == 2
    assert message in _json_failure(out, err, 2, argv[0])["error"]
    assert not (tmp_path / "o").exists()  # a failed plan leaves no empty folder


def _make_plan():
    """The synthetic plans of tests/mission (``make_plan``)."""
    spec = importlib.util.spec_from_file_location(
        "grammar_plans", TESTS / "mission" / "conftest.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.make_plan


make_plan = _make_plan()


@pytest.fixture
def plan_path(tmp_path) -> Path:
    plan = make_plan()  # passes (0.5, 0.8) and (1.0, 0.3)
    plan.save(tmp_path / "plan.json")
    crossing = make_plan()
    crossing.spec.planner.keep_out = [[0.7, 0.8, 0.0, 1.0]]  # a band across the path
    crossing.save(tmp_path / "crossing.json")
    return tmp_path / "plan.json"


def test_json_link_failure_exit_3_and_a_refused_tcp_link_is_one_line(plan_path):
    with socket.socket() as sock:  # a port nobody listens on
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    argv = ["upload", plan_path, "--connect", f"tcp:127.0.0.1:{port}", "--json"]
    proc = subprocess.run(  # a real process: pymavlink printed its retries on stdout
        [sys.executable, "-c", RUN, *map(str, argv)], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 3
    data = _json_failure(proc.stdout, proc.stderr, 3, "upload")
    assert "Connection refused" in data["error"] and "sleeping" not in proc.stdout + proc.stderr


def test_json_infeasible_exit_4(capsys, plan_path):
    crossing = plan_path.with_name("crossing.json")
    code, out, err = run(capsys, "export", crossing, "-o", plan_path.parent / "m", "--json")
    assert code == 4
    assert "keep-out 1" in _json_failure(out, err, 4, "export")["error"]
    assert not list(plan_path.parent.glob("m.*"))  # nothing written


def test_json_interrupted_exit_130(capsys, monkeypatch):
    from dcs_gcs.cli import science

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(science, "cmd_modes", interrupted)
    code, out, err = run(capsys, "modes", "--json")
    assert code == 130 and json.loads(out) == {"error": "interrupted", "exit": 130}
    assert err == "dcs-gcs modes: interrupted\n"


def test_without_json_a_failure_prints_nothing_on_stdout(capsys):
    code, out, err = run(capsys, "modes", "nothere.npz")
    assert code == 2 and out == "" and err.count("\n") == 1
