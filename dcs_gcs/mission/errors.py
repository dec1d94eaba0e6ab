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


#: Largest mission file read (bytes): 65 535 items, the most a mission has, take under 30 MB
#: in a QGC ``.plan``.
MAX_BYTES = 64 * 2**20


def read_text(path: Path) -> str:
    """The file's UTF-8 text (at most :data:`MAX_BYTES`), or a :class:`MissionFileError`
    naming why it cannot be read."""
    try:
        with path.open("rb") as f:
            data = f.read(MAX_BYTES + 1)
    except FileNotFoundError:
        raise MissionFileError(path, 0, "file", "no such file") from None
    except OSError as exc:
        raise MissionFileError(path, 0, "file", f"cannot read ({exc.strerror or exc})") from None
    if len(data) > MAX_BYTES:
        raise MissionFileError(path, 0, "file", f"larger than {MAX_BYTES >> 20} MiB")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise MissionFileError(path, line, "file", f"not UTF-8 text ({exc.reason})") from None
    return text.replace("\r\n", "\n").replace("\r", "\n")  # universal newlines
