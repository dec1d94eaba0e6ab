"""Every number the CLI takes is parsed by a typed option: finite, within its range, or one
line naming the option (property-based, over every option of every command)."""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import subprocess
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dcs_gcs.cli import build_parser, main
from dcs_gcs.cli.common import CONNECTION_URL, SIGNING_KEY, TARGET, number, spec_value

#: Text an operator (or a script) might give a number option.
NUMBER_TEXT = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e309", "-0", "1e-320", "0x10", "1_000", " 5", ""]),
    st.integers().map(str),
    st.floats().map(repr),
    st.text(max_size=6),
)


#: Option types that check a text and keep it (the link's URL, target and signing key).
LINK_TEXT = (CONNECTION_URL, TARGET, SIGNING_KEY)


def _number_options() -> list[tuple[str, argparse.Action]]:
    """(command, action) of every option of every command that takes a value."""
    out = []
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for command, parser in sub.choices.items():
        out += [(command, a) for a in parser._actions if a.type not in (None, *LINK_TEXT)]
    return out


OPTIONS = _number_options()


def test_no_option_takes_a_bare_int_or_float():
    """``type=float`` takes nan and inf, ``type=int`` any size: every number option has one
    of the typed parsers instead."""
    bare = [(c, a.dest) for c, a in OPTIONS if a.type in (int, float)]
    assert bare == [] and len(OPTIONS) >= 30


@given(st.sampled_from(OPTIONS), NUMBER_TEXT)
def test_an_option_value_is_finite_and_in_range_or_an_argparse_error(option, text):
    _, action = option
    try:
        value = action.type(text)
    except argparse.ArgumentTypeError as exc:
        assert "\n" not in str(exc) and len(str(exc)) < 200
        return
    assert isinstance(value, int | float) and not isinstance(value, bool)
    assert math.isfinite(value) and abs(value) <= (2**63 if isinstance(value, int) else 1e12)


@settings(max_examples=30)  # each builds the parser
@given(NUMBER_TEXT)
def test_a_bad_number_is_one_line_exit_2(tmp_path_factory, text):
    blocked = tmp_path_factory.getbasetemp() / "a-file"
    blocked.touch()
    with contextlib.redirect_stderr(io.StringIO()) as stderr:
        code = main(["plan", "--vmax", text, "-o", str(blocked / "out")])  # never made
    err = stderr.getvalue()
    if code == 2 and "argument --vmax" in err:
        assert err.count("\n") == 1 and err.startswith("dcs-gcs plan: error: argument --vmax: ")
    elif "more than any vehicle's" in err:  # a number, but no vehicle's speed (spec rule)
        assert code == 2 and err.count("\n") == 1 and float(text) * 10 > 1000
    elif "less than any vehicle's" in err:
        assert code == 2 and err.count("\n") == 1 and float(text) * 10 < 1e-3
    else:  # a valid v_max: the run goes on to the output directory, which cannot be made
        assert float(text) > 0 and "cannot create the output directory" in err


def test_spec_options_check_the_spec_keys_rule():
    m = spec_value("planner", "m")
    assert m("20") == 20
    for text, message in [
        ("21", "must be an integer from 1 to 20, got '21'"),
        ("2.5", "expected an integer from 1 to 20, got '2.5'"),
    ]:
        with pytest.raises(argparse.ArgumentTypeError, match=message):
            m(text)
    vmax = spec_value("trajectory", "v_max")
    with pytest.raises(argparse.ArgumentTypeError, match="expected a finite number"):
        vmax("inf")
    with pytest.raises(argparse.ArgumentTypeError, match="must be a number > 0, got '-1'"):
        vmax("-1")
    rate = number(0, 1000, above=True)
    assert rate("1000") == 1000.0
    with pytest.raises(
        argparse.ArgumentTypeError, match=r"expected a finite number > 0 and <= 1000"
    ):
        rate("0")


def test_help_and_version_still_exit_0(capsys):
    assert main(["--version"]) == 0 and "dcs-gcs" in capsys.readouterr().out
    assert main(["plan", "--help"]) == 0 and "--vmax" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("option", "text", "message"),
    [
        ("--connect", "bogus://x", "'bogus://x' is not a connection URL"),
        ("--connect", "udpout:127.0.0.1:99999", "port 99999 is out of range"),
        ("--target", "1:x", "target '1:x': expected SYS[:COMP]"),
        ("--signing-key", "123", "signing key must be 64 hex digits"),
    ],
)
def test_a_bad_link_argument_is_bad_input_exit_2(capsys, option, text, message):
    argv = ["upload", "p.json", "--connect", "udpout:127.0.0.1:9", option, text]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"dcs-gcs upload: error: argument {option}: ")
    assert message in err


BLAS = """
import json, os, sys
from threadpoolctl import threadpool_info
from dcs_gcs.cli import main, science

def report(args):
    blas = sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})
    print(json.dumps({"blas": blas, "env": os.environ.get("OPENBLAS_NUM_THREADS")}))
    return 0

science.cmd_modes = report
code = main(["modes"])
after = sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})
print(json.dumps({"after": after, "env": os.environ.get("OPENBLAS_NUM_THREADS")}))
sys.exit(code)
"""


@pytest.mark.parametrize("given", [None, "2"])
def test_a_command_runs_with_one_blas_thread_unless_the_environment_says(given):
    """Without a thread count in the environment a command runs with one BLAS thread, and
    so do the processes it starts (the environment says 1 within it); a count the user set
    is left alone. Outside the command the process is as it was."""
    from dcs_gcs.planner_process import THREAD_VARS

    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS}
    if given:
        env["OPENBLAS_NUM_THREADS"] = given
    proc = subprocess.run(
        [sys.executable, "-c", BLAS], env=env, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    during, after = (json.loads(line) for line in proc.stdout.splitlines())
    if given:
        assert during == {"blas": [2], "env": "2"} and after == {"after": [2], "env": "2"}
    else:
        assert during == {"blas": [1], "env": "1"}
        default = os.cpu_count() or 1  # OpenBLAS's own pool: one thread per core
        assert after == {"after": [default], "env": None}
