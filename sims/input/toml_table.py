"""Reading orthosim's TOML files (scenarios, check suites, tuning files) with errors that name the key.

`read_toml` parses a file; `Table` validates a table of it: typed getters, choices, unknown keys (the
closest valid name suggested), sub-tables and arrays of tables, every error a `ScenarioError` whose
message is `<dotted key> = <value given>: expected <what is allowed>`. The command line prints the
message (prefixed with the file or `--set` it came from) and exits 2, without a traceback.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any


class ScenarioError(ValueError):
    """Bad input: a scenario, check suite or tuning file, a built-in name or an override. The message
    names the dotted key, what was given and what is allowed; `source` is the file (or `--set`)."""

    def __init__(self, key: str, given: Any = None, expected: str = "", *, source: str | None = None,
                 message: str | None = None):
        self.key = key
        self.given = given
        self.expected = expected
        self.source = source
        if message is None:
            message = f"{key} = {show(given)}: expected {expected}"
        if source:
            message = f"{source}: {message}"
        super().__init__(message)

    def __reduce__(self):
        # whole across processes (a tune worker's error reaches the parent): the message as written
        return _rebuilt, (type(self), self.key, self.given, self.expected, self.source, str(self))

    def sourced(self, source: str, cls: type[ScenarioError] | None = None) -> ScenarioError:
        """This error as a `cls` (default: its own class), its message prefixed with `source` unless it
        names a source already."""
        cls = cls or type(self)
        if self.source is None:
            return cls(self.key, self.given, self.expected, source=source, message=str(self))
        return self if isinstance(self, cls) else _rebuilt(cls, self.key, self.given, self.expected, self.source,
                                                           str(self))


def _rebuilt(cls, key, given, expected, source, message) -> ScenarioError:
    err = cls(key, given, expected, message=message)
    err.source = source
    return err


def show(value: Any) -> str:
    """A value as it would be written in TOML (a table as "a table")."""
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "a table"
    return repr(value)


def builtin_stems(folder: Path) -> list[str]:
    """Names of the built-in files in `folder`: the stems of its .toml files, sorted."""
    return sorted(p.stem for p in folder.glob("*.toml"))


def resolve_file(text: str, folder: Path, what: str, error: type[ScenarioError] = ScenarioError,
                 key: str | None = None) -> Path:
    """The TOML file of a built-in name in `folder` or of a path, else `error` naming `key` (default
    `what`): "a built-in <what> (…) or the path of an existing .toml file"."""
    names = builtin_stems(folder)
    if text in names:
        return folder / f"{text}.toml"
    path = Path(text).expanduser()
    if path.is_file():
        return path
    raise error(what if key is None else key, text,
                f"a built-in {what} (" + ", ".join(names) + ") or the path of an existing .toml file")


def read_toml(path: Path, key: str = "scenario") -> dict[str, Any]:
    """The parsed file; errors name `key`, what the file was given as (e.g. "scenario", "SUITE")."""
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise ScenarioError(key, str(path), f"a readable file ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ScenarioError(key, str(path), "a UTF-8 text file") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(key, message=f"{path}: malformed TOML: {exc}") from None


REQUIRED = object()

_KIND_TEXT = {"float": "a number", "int": "an integer", "str": "a string", "bool": "true or false",
              "floats": "a list of numbers", "ints": "a list of integers", "strs": "a list of strings"}


class Table:
    """A TOML table being validated: typed getters that name the dotted key in every error."""

    def __init__(self, data: Any, path: str):
        if not isinstance(data, dict):
            raise ScenarioError(path or "scenario", data, "a table")
        self.data = data
        self.path = path

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def has(self, name: str) -> bool:
        return name in self.data

    def sub(self, name: str) -> "Table":
        return Table(self.data.get(name, {}), self.key(name))

    def tables(self, name: str, what: str) -> list["Table"]:
        """An array of tables `[[name]]` (at least one), each a `Table` keyed `name[i]`; `what` for errors."""
        items = self.data.get(name)
        if not isinstance(items, list) or not items or not all(isinstance(i, dict) for i in items):
            raise ScenarioError(self.key(name), items, what)
        return [Table(item, f"{self.key(name)}[{i}]") for i, item in enumerate(items)]

    def get(self, name: str, kind: str, default: Any = REQUIRED) -> Any:
        """kind: 'float', 'int', 'str', 'bool', or a list of them: 'floats', 'ints', 'strs' (a tuple)."""
        if name not in self.data:
            if default is REQUIRED:
                raise ScenarioError(self.key(name), message=f"{self.key(name)} is missing: expected "
                                    f"{_KIND_TEXT[kind]}")
            return default
        return convert(self.key(name), self.data[name], kind)

    def choice(self, name: str, allowed: Sequence[str], default: Any = REQUIRED) -> str:
        value = self.get(name, "str", default)
        if value not in allowed:
            raise ScenarioError(self.key(name), value, "one of " + ", ".join(f'"{a}"' for a in allowed))
        return value

    def reject_unknown(self, valid: Sequence[str]) -> None:
        for name in self.data:
            if name not in valid:
                raise ScenarioError(self.key(name), message=unknown_message(self.key(name), name, valid))


def unknown_message(dotted: str, name: str, valid: Sequence[str]) -> str:
    """`unknown key 'a.b'; did you mean 'a.c'? (valid here: ...)`."""
    close = difflib.get_close_matches(name, list(valid), n=1, cutoff=0.5)
    prefix = dotted[: -len(name)]
    hint = f"; did you mean '{prefix}{close[0]}'?" if close else ""
    return f"unknown key '{dotted}'{hint} (valid here: {', '.join(sorted(valid)) or 'none'})"


_ITEM_KIND = {"floats": "float", "ints": "int", "strs": "str"}


def convert(key: str, value: Any, kind: str) -> Any:
    """`value` checked as `kind` (see `Table.get`); a float is finite, an int is not a bool."""
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(key, value, "a number")
        value = float(value)
        if not math.isfinite(value):
            raise ScenarioError(key, value, "a finite number")
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(key, value, "an integer")
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise ScenarioError(key, value, "a string")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise ScenarioError(key, value, "true or false")
        return value
    if kind in _ITEM_KIND:
        if not isinstance(value, list):
            raise ScenarioError(key, value, _KIND_TEXT[kind])
        return tuple(convert(f"{key}[{i}]", v, _ITEM_KIND[kind]) for i, v in enumerate(value))
    raise AssertionError(kind)


def require(key: str, value: Any, ok: bool, expected: str) -> None:
    """Raise `key = value: expected <expected>` unless `ok`."""
    if not ok:
        raise ScenarioError(key, value, expected)
