"""Text files a user hands a command (rows, lists, keys, configs), read whole or refused in one
line that names the option and the file."""

from __future__ import annotations

from pathlib import Path

from wastesort.errors import ConfigError


def read_text(path: Path, field: str) -> str:
    """The file's text; a missing file, a folder, one that cannot be read or is not UTF-8 is a
    ConfigError naming `field` and the file."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise ConfigError(field, "no such file", str(path)) from None
    except IsADirectoryError:
        raise ConfigError(field, "a folder, not a file", str(path)) from None
    except OSError as e:
        raise ConfigError(field, f"cannot be read ({e.strerror or type(e).__name__})",
                          str(path)) from None  # fmt: skip
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(field, f"not UTF-8 text (byte {e.start})", str(path)) from None
