"""Every example mission in missions/ loads, validates and survives a TOML round trip."""

from pathlib import Path

import pytest

from dcs_gcs.flow import DoubleGyre
from dcs_gcs.flow.defaults import fitted
from dcs_gcs.spec import MissionSpec
from dcs_gcs.trajectory import clearance

MISSIONS = sorted((Path(__file__).resolve().parents[1] / "missions").glob("*.toml"))


def test_the_examples_are_there():
    assert {p.name for p in MISSIONS} >= {"double_gyre.toml", "paper.toml", "keep_out.toml"}


@pytest.mark.parametrize("path", MISSIONS, ids=lambda p: p.name)
def test_mission_loads_and_round_trips(path, tmp_path):
    spec = MissionSpec.load(path)
    spec.validate(str(path))
    copy = tmp_path / path.name
    spec.save(copy)
    assert MissionSpec.load(copy).to_dict() == spec.to_dict()
    flow = spec.flow.open()
    for name in ("start", "goal"):
        x, y = getattr(spec.trajectory, name)
        assert flow.bounds.contains(x, y)
    if spec.planner.keep_out:
        import numpy as np

        ends = np.array([spec.trajectory.start, spec.trajectory.goal])
        margin = spec.keep_out_margin() / spec.geo.length_scale  # planning refuses closer ends
        assert (clearance(ends, np.array(spec.planner.keep_out)) >= margin).all()


def test_default_mission_is_the_issue_setting():
    spec = MissionSpec.load(next(p for p in MISSIONS if p.name == "double_gyre.toml"))
    # the defaults as fitted to the double gyre (start, goal, v_max, a_max are left unset in
    # MissionSpec() and fitted to the flow when planning)
    default = fitted(MissionSpec(), DoubleGyre())
    assert spec.to_dict() == {**default.to_dict(), "name": "double-gyre"}
    t = spec.trajectory
    assert (t.start, t.goal, t.v_max, spec.planner.m) == ([0.1, 0.1], [1.9, 0.9], 0.7, 5)


def test_paper_mission_is_the_papers_setting():
    spec = MissionSpec.load(next(p for p in MISSIONS if p.name == "paper.toml"))
    p = spec.planner
    assert (p.method, p.c1, p.c2, p.m, p.ordering) == ("cs", 20, 7, 5, "shuffle")
    t = spec.trajectory
    assert not t.rest_at_ends and t.a_max >= 100  # the paper has neither constraint
