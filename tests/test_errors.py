"""``output_directory``: a failed block leaves no empty folder it made, and nothing else goes."""

from __future__ import annotations

import pytest

from dcs_gcs.errors import DcsError, output_directory


def test_the_folders_a_failed_block_made_are_removed(tmp_path):
    target = tmp_path / "a" / "b" / "c"
    with pytest.raises(DcsError), output_directory(target) as out:
        assert out == target and out.is_dir()
        raise DcsError("the command failed")
    assert not (tmp_path / "a").exists() and tmp_path.is_dir()


def test_an_interrupt_counts_as_a_failure(tmp_path):
    with pytest.raises(KeyboardInterrupt), output_directory(tmp_path / "o"):
        raise KeyboardInterrupt
    assert not (tmp_path / "o").exists()


def test_what_was_written_and_what_was_there_stay(tmp_path):
    (tmp_path / "a").mkdir()
    with pytest.raises(DcsError), output_directory(tmp_path / "a" / "b" / "c") as out:
        (out.parent / "partial.csv").write_text("m,E\n")  # written before the failure
        raise DcsError("the command failed")
    assert not (tmp_path / "a" / "b" / "c").exists()
    assert (tmp_path / "a" / "b" / "partial.csv").is_file()  # b is kept with what it holds


def test_a_block_that_succeeds_keeps_its_folder(tmp_path):
    with output_directory(tmp_path / "o") as out:
        pass
    assert out.is_dir()


def test_a_folder_that_cannot_be_made_is_one_error(tmp_path):
    (tmp_path / "file").write_text("")
    with (
        pytest.raises(DcsError, match="cannot create the output directory"),
        output_directory(tmp_path / "file" / "o"),
    ):
        pass
