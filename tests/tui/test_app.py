"""The app frame: tabs by digit keys, escape out of fields, log panel, terminal sizes, file
dialogs, form fields, the confirmation policy."""

from __future__ import annotations

import pytest

from dcs_gcs.tui.app import VIEWS
from dcs_gcs.tui.screens.pick import FilePicker
from dcs_gcs.tui.widgets.field_map import FieldMap


@pytest.mark.parametrize("size", [(80, 24), (132, 43)])
def test_every_view_fits_the_terminal(tui, size):
    async def scenario(app, pilot):
        await tui.flow_loaded(app, pilot)
        for i, (tab, _, _) in enumerate(VIEWS):
            await pilot.press(str(i + 1))
            await pilot.pause()
            view = app.query_one(f"#{tab}-view")
            assert app.query_one("#tabs").active == tab
            assert app.focused is not None and view in app.focused.ancestors_with_self
            region = view.region
            assert region.width == size[0] and region.bottom <= size[1] - 1  # footer below
            for fmap in view.query(FieldMap):
                assert fmap.region.width >= 24 and fmap.region.height >= 7, (tab, fmap.id)
                assert fmap.region.right <= size[0]
                if fmap.has_field:
                    width, height, _ = fmap.map_size()
                    assert width >= 20 and height >= 5, (tab, fmap.id, width, height)
        footer = app.query_one("Footer")
        assert footer.region.y == size[1] - 1 and footer.region.height == 1
        # the Plan map is usable (not 28 x 7), and the Vehicle view's flight panel (status,
        # progress, upload result) is in view without scrolling
        await pilot.press("2")
        width, height, _ = app.query_one("#plan-map").map_size()
        assert width >= 40 and height >= 10, (width, height)
        await pilot.press("3")
        side = app.query_one("#vehicle-side")
        for wid in ("#vehicle-status", "#vehicle-way", "#vehicle-progress", "#vehicle-mission"):
            region = app.query_one(wid).region
            assert region.height >= 1 and region.bottom <= side.region.bottom, wid

    tui.run(tui.app(), scenario, size=size)


def test_escape_leaves_a_field_and_log_toggles(tui):
    async def scenario(app, pilot):
        app.query_one("#flow-path").focus()
        await pilot.press("1", "escape")  # "1" is typed into the field, not a tab switch
        assert app.query_one("#flow-path").value.endswith("1")
        assert app.focused is app.query_one("#flow-map")
        await pilot.press("ctrl+l")
        assert not app.query_one("#log").display
        await pilot.press("ctrl+l")
        assert app.query_one("#log").display

    tui.run(tui.app(), scenario)


@pytest.mark.parametrize(("tab", "key"), [("1", "o"), ("2", "l"), ("4", "o")])
def test_file_dialogs_take_a_typed_path(tui, tmp_path, tab, key):
    """Flow o, Plan l, Reconstruct o: the path input has the focus (typing works at once,
    with a hint); a folder's path browses there; enter in the tree does not fold it away."""
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "flow.npz").write_bytes(b"")

    async def scenario(app, pilot):
        await tui.flow_loaded(app, pilot)
        await pilot.press(tab, key)
        picker = app.screen
        assert isinstance(picker, FilePicker)
        field = picker.query_one("#picker-path")
        assert app.focused is field
        assert "type a path" in str(picker.query_one(".hint").render())
        await pilot.press(*"sub", "enter")  # a folder: shown in the tree, the dialog stays
        tree = picker.query_one("#picker-tree")
        assert app.screen is picker and tree.path == tmp_path / "sub" and field.value == ""
        await pilot.press("tab")
        assert app.focused is tree
        await pilot.press("enter")  # on the first entry; the tree stays unfolded
        assert app.screen is picker and tree.root.is_expanded and not tree.show_root
        await pilot.press("escape")
        assert not isinstance(app.screen, FilePicker)

    tui.run(tui.app(), scenario)


def test_a_tabbed_into_field_keeps_its_value_and_shows_its_focus(tui):
    async def scenario(app, pilot):
        await tui.flow_loaded(app, pilot)
        await pilot.press("2")
        form = app.query_one("#plan-form")
        form.field_widget("flow.source").focus()
        await pilot.press("tab")
        m = form.field_widget("planner.m")
        assert app.focused is m and m.value == "5"
        assert m.selection.is_empty and m.cursor_position == len(m.value)
        await pilot.press("7")
        assert m.value == "57"  # the key edits the value, it does not replace it
        label = m.parent.query_one(".field-label")
        other = form.field_widget("planner.c1").parent.query_one(".field-label")
        assert label.styles.text_style.bold and not other.styles.text_style.bold
        assert label.styles.color != other.styles.color

    tui.run(tui.app(), scenario)


def test_confirmations_follow_yes_and_the_spec(tui):
    async def scenario(app, pilot):
        await pilot.press("2")
        assert app.confirmations()
        app.query_one("#plan-form").field_widget("mission.confirm").value = "false"
        await pilot.pause()
        assert not app.confirmations()  # mission.confirm = false
        app.query_one("#plan-form").field_widget("mission.confirm").value = "true"
        await pilot.pause()
        assert app.confirmations()
        app.confirm = False  # dcs-gcs tui --yes
        assert not app.confirmations()

    tui.run(tui.app(), scenario)
