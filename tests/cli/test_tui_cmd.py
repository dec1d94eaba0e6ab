"""``dcs-gcs tui``: registered with its options (the app itself is tested in tests/tui)."""

from __future__ import annotations

from dcs_gcs.cli import build_parser
from dcs_gcs.cli.tui_cmd import run


def test_tui_command_parses_its_options():
    args = build_parser().parse_args(["tui", "--spec", "m.toml", "--flow", "f.npz"])
    assert args.func is run and args.spec == "m.toml" and args.flow == "f.npz"
    args = build_parser().parse_args(["tui"])
    assert args.spec is None and args.flow is None and not args.yes and args.via == "pymavlink"
    args = build_parser().parse_args(["tui", "--yes", "--via", "mavsdk"])
    assert args.yes and args.via == "mavsdk"
