"""The errors ilc_mj reports to a user as one line (the CLI prints them without a traceback)."""

from __future__ import annotations


class IlcError(Exception):
    """Base class: a problem the user can fix, stated in one line."""


class ConfigError(IlcError, ValueError):
    """A task file or an override is invalid: names the file, the key and the value."""

    def __init__(self, where: str, key: str, message: str):
        self.where = where
        self.key = key
        super().__init__(f"{where}: {key}: {message}" if key else f"{where}: {message}")


class UnknownTaskError(IlcError, KeyError):
    """A task name that is not in the catalogue."""

    def __init__(self, name: str, close: list[str]):
        self.name = name
        self.close = close
        hint = f"; closest: {', '.join(close)}" if close else ""
        super().__init__(f"unknown task {name!r}{hint} (ilc-mj list shows all)")

    def __str__(self) -> str:  # KeyError would quote the message
        return self.args[0]


class DivergenceError(IlcError, RuntimeError):
    """The simulation produced non-finite or runaway states."""
