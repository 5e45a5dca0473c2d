"""Load a YAML file into a pydantic model; errors name the file, the key and the allowed range."""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

CONFIG_DIR = Path(__file__).resolve().parent

M = TypeVar("M", bound=BaseModel)


class ConfigError(ValueError):
    """A configuration file that cannot be used: the message names file, key and what is allowed."""

    def __init__(self, path: str | Path, key: str, problem: str) -> None:
        self.path = str(path)
        self.key = key
        self.problem = problem
        super().__init__(f"{self.path}: {key}: {problem}")


def resolve(path: str | Path, kind: str | None = None) -> Path:
    """Find a config file: an existing path, or a name under ``configs/<kind>/`` (``.yaml`` optional)."""
    p = Path(path)
    if p.is_file():
        return p
    if kind is not None:
        for cand in (CONFIG_DIR / kind / p, CONFIG_DIR / kind / f"{p}.yaml", CONFIG_DIR / kind / p.name):
            if cand.is_file():
                return cand
    raise ConfigError(path, "<file>", f"no such config file (looked in . and {CONFIG_DIR / (kind or '')})")


def load_yaml(path: str | Path, kind: str | None = None) -> tuple[Path, dict[str, Any]]:
    """Read a YAML mapping; returns the resolved path and the mapping."""
    p = resolve(path, kind)
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "<yaml>"
        raise ConfigError(p, where, f"not valid YAML: {exc}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(p, "<root>", f"must be a mapping, got {type(data).__name__}")
    return p, data


def _format_loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "<root>"


def validate(model: type[M], data: dict[str, Any], path: str | Path = "<dict>") -> M:
    """Validate a mapping against ``model``; the first error becomes a :class:`ConfigError`."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        key = _format_loc(tuple(err.get("loc", ())))
        msg = err.get("msg", "invalid")
        ctx = err.get("ctx") or {}
        allowed = ", ".join(f"{k} {v}" for k, v in ctx.items() if k in ("ge", "gt", "le", "lt", "expected"))
        got = err.get("input")
        problem = f"{msg}" + (f" (allowed: {allowed})" if allowed else "")
        if not isinstance(got, (dict, list)):
            problem += f"; got {got!r}"
        raise ConfigError(path, key, problem) from None


def load_model(model: type[M], path: str | Path, kind: str | None = None) -> M:
    """Load and validate ``path`` (or ``configs/<kind>/<path>.yaml``) as ``model``."""
    p, data = load_yaml(path, kind)
    return validate(model, data, p)


class Strict(BaseModel):
    """The base of every config model: an unknown key is an error (a typo must not fall back to a default)."""

    model_config = ConfigDict(extra="forbid")
