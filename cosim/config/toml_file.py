"""Reading a scenario file's TOML: every problem one line naming the file (the loader's boundary)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from lbkan_fmu.errors import ConfigError


#: The one line for a file nested deeper than Python's recursion limit lets the reader (or the checks) go.
TOO_DEEP = "nested too deeply (arrays, inline tables or keys hundreds of levels deep); a scenario needs a few"


def read_toml(path) -> dict:
    """The parsed TOML of a scenario file; every problem a one-line :class:`ConfigError` naming the file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: scenario file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read scenario file ({exc.__class__.__name__}: {exc})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:          # tomllib reads nested arrays and inline tables recursively
        raise ConfigError(f"{path}: {TOO_DEEP}") from None
