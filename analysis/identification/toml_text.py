"""TOML values as text, for the files the identification writes (stdlib tomllib only reads)."""

from __future__ import annotations


def toml_value(v: object) -> str:
    """A string, boolean, number or list of them as a TOML value (numbers by ``repr``: exact)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(map(toml_value, v)) + "]"
    return repr(v)
