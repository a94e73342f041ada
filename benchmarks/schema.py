"""The schema of ``results.json`` and a validator (no jsonschema dependency).

``results.json`` is ``{"schema_version": 1, "created": ISO time, "command": [...],
"records": [record, ...]}``; a record is one run:

| key | type | meaning |
|---|---|---|
| suite | str | quick, thesis, units, speed, peers, data |
| name | str | the run within the suite |
| params | dict | its arguments (unit, learner, mode, plant, sizes, ...) |
| seed | int or null | the seed of its data |
| metrics | dict | measured figures (NRMSE, divergence sample, seconds, verdicts) |
| seconds | float | wall time of the run |
| status | "ok" or "error" | whether it ran |
| error | str or null | the error of a failed run |
| versions | dict | package versions |
| machine | dict | platform and cores |
"""

from __future__ import annotations

from typing import Any

SCHEMA_VERSION = 1

RECORD_FIELDS: dict[str, tuple[type, ...]] = {
    "suite": (str,),
    "name": (str,),
    "params": (dict,),
    "seed": (int, type(None)),
    "metrics": (dict,),
    "seconds": (float, int),
    "status": (str,),
    "error": (str, type(None)),
    "versions": (dict,),
    "machine": (dict,),
}


def validate(document: dict[str, Any]) -> None:
    """Raise ``ValueError`` naming the first field of ``document`` that breaks the schema."""
    if not isinstance(document, dict):
        raise ValueError(f"results must be a JSON object, got {type(document).__name__}")
    if document.get("schema_version") != SCHEMA_VERSION:
        raise ValueError(
            f"schema_version must be {SCHEMA_VERSION}, got {document.get('schema_version')!r}"
        )
    records = document.get("records")
    if not isinstance(records, list):
        raise ValueError("results must hold a list 'records'")
    for i, rec in enumerate(records):
        if not isinstance(rec, dict):
            raise ValueError(f"records[{i}] must be an object")
        for key, types in RECORD_FIELDS.items():
            if key not in rec:
                raise ValueError(f"records[{i}] lacks {key!r}")
            if not isinstance(rec[key], types):
                raise ValueError(
                    f"records[{i}][{key!r}] must be {' or '.join(t.__name__ for t in types)}, "
                    f"got {type(rec[key]).__name__}"
                )
        if rec["status"] not in ("ok", "error"):
            raise ValueError(
                f"records[{i}]['status'] must be 'ok' or 'error', got {rec['status']!r}"
            )
