"""The JSON Schemas of every command's ``--json`` output, shipped in ``pendulab/schemas/``.

``schema(command)`` reads one (``analyze``, ``size``, ``design``, ``cosim``, ``study``,
``montecarlo``, ``identify``, ``trim``, ``balance``); :data:`COMMANDS` lists them. Validate with any JSON Schema (2020-12) tool, e.g.
``jsonschema.validate(data, pendulab.jsonschemas.schema("cosim"))``.
"""
from __future__ import annotations

import json
from importlib import resources

__all__ = ["COMMANDS", "schema", "schema_path"]

COMMANDS = ("analyze", "size", "design", "cosim", "study", "montecarlo", "identify", "trim", "balance")


def schema_path(command: str):
    """The packaged file of ``command``'s schema (a ``Traversable``)."""
    if command not in COMMANDS:
        raise ValueError(f"no JSON schema for {command!r}; known: {', '.join(COMMANDS)}")
    return resources.files("pendulab").joinpath("schemas", f"{command}.schema.json")


def schema(command: str) -> dict:
    """``command``'s JSON Schema as a dict."""
    return json.loads(schema_path(command).read_text(encoding="utf-8"))
