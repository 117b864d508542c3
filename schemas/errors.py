"""One error type for bad input, naming the file, the record and the field."""
from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError


class DataError(Exception):
    """Bad input: ``file`` is the path, ``record`` the index or id, ``field`` the field name."""

    def __init__(self, file: str | Path, record: object, field: str | None, message: str):
        self.file = str(file)
        self.record = record
        self.field = field
        self.message = message
        super().__init__(str(self))

    def __reduce__(self):
        # A task's error travels from its worker process to the runner by pickle, which by
        # default calls the class with ``args`` (one string) and would fail here.
        return type(self), (self.file, self.record, self.field, self.message)

    def __str__(self) -> str:
        where = f"{self.file}: record {self.record}"
        if self.field:
            where += f", field {self.field!r}"
        return f"{where}: {self.message}"


def from_validation_error(file: str | Path, record: object, err: ValidationError) -> DataError:
    """The first pydantic error as a DataError (its location becomes the field)."""
    first = err.errors()[0]
    field = ".".join(str(p) for p in first.get("loc", ())) or None
    return DataError(file, record, field, first.get("msg", "invalid"))


def read_json(path: str | Path) -> object:
    """JSON from a file, with a DataError (not a traceback) when it is empty or malformed."""
    import json

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DataError(path, "-", None, f"cannot read: {exc.strerror or exc}") from None
    if not text.strip():
        raise DataError(path, "-", None, "empty file")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataError(path, f"line {exc.lineno}", None, f"malformed JSON: {exc.msg}") from None
