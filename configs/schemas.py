"""JSON Schemas of the Zenoh payloads (README, "Zenoh keys"). Every JSON payload carries ``"schema": "name/version"``;
the schema file is ``configs/schemas/<name>.v<version>.json``. Tests validate messages with :func:`validate_message`.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Any

import jsonschema

SCHEMA_DIR = Path(__file__).resolve().parent / "schemas"


class SchemaError(ValueError):
    """A payload without a known schema, or one that does not satisfy it."""


def schema_path(schema_id: str) -> Path:
    """``"uav.sim_truth/1"`` -> ``configs/schemas/uav.sim_truth.v1.json``."""
    name, sep, version = schema_id.partition("/")
    if not sep or not name or not version.isdigit():
        raise SchemaError(f"schema id {schema_id!r} must look like 'name/<integer version>'")
    return SCHEMA_DIR / f"{name}.v{version}.json"


@lru_cache(maxsize=None)
def load_schema(schema_id: str) -> dict[str, Any]:
    p = schema_path(schema_id)
    if not p.is_file():
        raise SchemaError(f"no JSON Schema for {schema_id!r} (expected {p})")
    return json.loads(p.read_text())


@lru_cache(maxsize=None)
def validator(schema_id: str) -> jsonschema.Draft202012Validator:
    """The schema checked against the 2020-12 meta-schema once, and its validator (``jsonschema.validate`` checks
    the schema again on every call: 25 ms a message, over a minute for one flight record)."""
    schema = load_schema(schema_id)
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def validate_message(msg: dict[str, Any]) -> None:
    """Validate a decoded payload against the schema its ``schema`` field names. Raises :class:`SchemaError`."""
    sid = msg.get("schema") if isinstance(msg, dict) else None
    if not isinstance(sid, str):
        raise SchemaError("payload has no 'schema' string field")
    exc = jsonschema.exceptions.best_match(validator(sid).iter_errors(msg))  # the error jsonschema.validate raises
    if exc is not None:
        where = "/".join(str(p) for p in exc.absolute_path) or "<root>"
        raise SchemaError(f"{sid}: {where}: {exc.message}")
