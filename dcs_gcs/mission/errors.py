"""Errors of mission files: each names the file, the line and the field."""

from __future__ import annotations

from pathlib import Path

from dcs_gcs.errors import SpecError


class MissionFileError(SpecError):
    """A malformed ``.plan`` or ``.waypoints`` file.

    The message reads ``FILE:LINE: FIELD: problem``; ``path``, ``line`` (1-based, 0 when
    unknown) and ``field`` are kept as attributes.
    """

    def __init__(self, path: str | Path, line: int, field: str, problem: str):
        self.path = str(path)
        self.line = int(line)
        self.field = field
        self.problem = problem
        where = f"{self.path}:{self.line}" if self.line else self.path
        super().__init__(f"{where}: {field}: {problem}")


def read_text(path: Path) -> str:
    """The file's UTF-8 text, or a :class:`MissionFileError` naming why it cannot be read."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionFileError(path, 0, "file", "no such file") from None
    except UnicodeDecodeError as exc:
        raise MissionFileError(path, 0, "file", f"not UTF-8 text ({exc.reason})") from None
