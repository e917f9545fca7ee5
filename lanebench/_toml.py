"""TOML reading on every supported Python: the standard library's ``tomllib`` (3.11+) or ``tomli`` (3.10)."""

from __future__ import annotations

try:
    from tomllib import TOMLDecodeError, loads
except ModuleNotFoundError:  # Python 3.10: the same parser, packaged as tomli (a dependency there)
    from tomli import TOMLDecodeError, loads

__all__ = ["TOMLDecodeError", "loads"]
