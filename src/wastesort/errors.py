"""Errors a user can cause. Each carries a one-line message that names the field or file at fault.

The CLI turns any `WastesortError` into that line on stderr and exit code 2; anything else is a bug.
"""


class WastesortError(Exception):
    """Base of every user-facing error."""


class ConfigError(WastesortError):
    """A configuration value is missing, of the wrong type, or out of range; `source` is the file
    it was read from, if any."""

    def __init__(self, field: str, problem: str, source: str | None = None):
        self.field, self.problem = field, problem
        # A field named in a file can hold a line break or a control character: quoted, the
        # message stays the one line it promises.
        shown = field if str(field).isprintable() else repr(field)
        super().__init__(f"{source + ': ' if source else ''}{shown}: {problem}")


class RobotModelMissing(WastesortError):
    """A MuJoCo Menagerie robot could not be found or loaded."""
