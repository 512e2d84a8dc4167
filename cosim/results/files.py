"""Files written whole or not at all: JSON, TOML and figures (each under a
temporary ``*.tmp`` name, then renamed), and the versions that shape the numbers."""
from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["write_text", "write_json", "write_toml", "toml_text", "save_figure", "versions"]


def write_text(path: Path, text: str) -> None:
    """``text`` into ``path`` as UTF-8 with LF line ends, under a temporary name first."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
    os.replace(tmp, path)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _toml_key(name: str) -> str:
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else json.dumps(name)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        if not math.isfinite(v):
            raise ValueError(f"TOML has no value for {v!r} here")
        return repr(float(v))
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise ValueError(f"TOML has no value for {v!r}")


def toml_text(tables: dict[str, Any], header: str = "") -> str:
    """Nested dicts of TOML values as TOML text: a ``[table]`` per dict that
    holds values, ``header`` lines as comments first (``tomllib`` reads it back
    to the same dicts)."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]

    def emit(path: list[str], table: dict[str, Any]) -> None:
        values = {k: v for k, v in table.items() if not isinstance(v, dict)}
        subtables = {k: v for k, v in table.items() if isinstance(v, dict)}
        if path and (values or not subtables):
            lines.extend(["", "[" + ".".join(map(_toml_key, path)) + "]"])
        lines.extend(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in values.items())
        for k, v in subtables.items():
            emit([*path, k], v)

    emit([], tables)
    return "\n".join(lines).lstrip("\n") + "\n"


def write_toml(path: str | Path, tables: dict[str, Any], header: str = "") -> Path:
    """:func:`toml_text` written atomically (a temporary name, then renamed)."""
    path = Path(path)
    write_text(path, toml_text(tables, header))
    return path


def write_json(path: str | Path, data: dict[str, Any]) -> Path:
    path = Path(path)
    write_text(path, json.dumps(_jsonable(data), indent=2, sort_keys=False) + "\n")
    return path


def save_figure(fig, path: str | Path, **kwargs: Any) -> str:
    """``fig.savefig`` under a temporary name, renamed when complete; returns the file name."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", **kwargs)
    os.replace(tmp, path)
    return path.name


def versions() -> dict[str, str]:
    """Versions of the pieces that shape the numbers."""
    import platform

    import fmpy
    return {"python": platform.python_version(), "numpy": np.__version__,
            "fmpy": getattr(fmpy, "__version__", "?"), "platform": platform.platform()}
