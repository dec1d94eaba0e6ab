"""The spec form: TOML-typed fields, validation through MissionSpec, load and save."""

from __future__ import annotations

from dcs_gcs.spec import MissionSpec
from dcs_gcs.tui.widgets.spec_form import FIELDS, field_of_error, format_value, parse_value


def test_values_read_as_toml_and_back():
    assert parse_value("5") == 5 and parse_value("0.7") == 0.7
    assert parse_value("0.1, 0.2") == [0.1, 0.2] and parse_value("[1, 2]") == [1, 2]
    assert parse_value("[[0.5, 0.7, 0.2, 0.4]]") == [[0.5, 0.7, 0.2, 0.4]]
    assert parse_value("") is None and parse_value("abc") == "abc"
    for value in (5, 0.7, [0.1, 0.2], [[0.5, 0.7, 0.2, 0.4]], "qr"):
        assert parse_value(format_value(value)) == value
    # every spec key has a field, and the error of each names it
    spec = MissionSpec().to_dict()
    names = {f.name for f in FIELDS}
    for section, table in spec.items():
        if isinstance(table, dict):
            assert {f"{section}.{k}" for k in table} <= names
    assert field_of_error("spec: planner.m must be an integer >= 1, got 0").name == "planner.m"
    assert field_of_error("spec: planner.method must be one of").name == "planner.method"


def test_form_validates_saves_and_loads(tui, tmp_path):
    async def scenario(app, pilot):
        await tui.flow_loaded(app, pilot)
        await pilot.press("2")
        form = app.query_one("#plan-form")
        m = form.field_widget("planner.m")
        m.value = "x"
        await pilot.pause()
        assert "planner.m: expected an integer, got 'x'" in form.error
        assert m.has_class("invalid") and app.query_one("#spec-error").display
        m.value = "0"
        await pilot.pause()
        assert "planner.m must be an integer from 1 to 20" in form.error
        # saving an invalid form is refused with a message, nothing written
        app.query_one("#plan-map").focus()
        await pilot.press("s")
        await tui.notified(pilot, "spec not saved")
        assert not (tmp_path / "mission.toml").exists()
        m.value = "4"
        form.field_widget("trajectory.start").value = "0.2, 0.3"
        form.field_widget("planner.method").value = "qr"
        await pilot.pause()
        assert form.error == "" and not m.has_class("invalid")
        assert not app.query_one("#spec-error").display
        await pilot.press("s")
        saved = MissionSpec.load(tmp_path / "mission.toml")
        assert saved.planner.m == 4 and saved.planner.method == "qr"
        assert saved.trajectory.start == [0.2, 0.3]
        # the start marker follows the form
        start = next(mk for mk in app.query_one("#plan-map").markers if mk.text == "S")
        assert (start.x, start.y) == (0.2, 0.3)

    tui.run(tui.app(flow="double-gyre"), scenario)


def test_spec_given_at_start_and_bad_spec_files(tui, tmp_path):
    good = tmp_path / "good.toml"
    spec = MissionSpec()
    spec.planner.m = 3
    spec.trajectory.v_max = 0.5
    spec.save(good)
    bad = tmp_path / "bad.toml"
    bad.write_text("[planner]\nm = 'three'\n")

    async def scenario(app, pilot):
        await pilot.press("2")
        form = app.query_one("#plan-form")
        assert form.field_widget("planner.m").value == "3"
        assert form.field_widget("trajectory.v_max").value == "0.5"
        view = app.query_one("#plan-view")
        assert not view.load_spec(bad)
        await pilot.pause()
        await tui.notified(pilot, "bad.toml: planner.m: expected an integer")
        assert form.field_widget("planner.m").value == "3"  # the form is kept
        assert not view.load_spec(tmp_path / "nope.toml")
        await pilot.pause()
        assert "nope.toml: no such file" in tui.log_text(app)

    tui.run(tui.app(spec_path=good), scenario)
