"""Typed YAML files (a scenario, the teachers) loaded with Drake's `yaml_load_typed`, after
a check of the document's keys and value types that names the file and the exact key of
any mistake (with the closest valid key).

`yaml_load_typed` says "The fields ['x'] were unknown to the schema" without saying where;
the walk over the document here names the key's full path.

This module has no `from __future__ import annotations`: the check reads the schemas'
field types, which that import would turn into strings.
"""

import dataclasses as dc
import difflib
import os
import typing
from pathlib import Path
from typing import Any

import yaml
from pydrake.common.yaml import yaml_load_typed

from perception.files import DataFormatError


class ScenarioError(DataFormatError):
    """A scenario file that cannot be used; the message names the file and the key."""


def yaml_error(err: yaml.YAMLError, where: str | os.PathLike) -> "ScenarioError":
    """A YAML parser's or constructor's error as the product's, at its line and column."""
    mark = getattr(err, "problem_mark", None)
    at = f"line {mark.line + 1} column {mark.column + 1}" if mark else "document"
    problem = getattr(err, "problem", None) or str(err)
    return ScenarioError(at, f"malformed YAML ({problem})", path=where)


class _Tagged:
    """A YAML node written with a tag (`!Rpy {deg: [...]}`): the tag and its value."""

    def __init__(self, tag: str, value: Any) -> None:
        self.tag = tag
        self.value = value


class _TagKeepingLoader(yaml.SafeLoader):
    pass


def _construct_tagged(loader: yaml.SafeLoader, suffix: str, node: yaml.Node) -> _Tagged:
    if isinstance(node, yaml.MappingNode):
        value: Any = loader.construct_mapping(node, deep=True)
    elif isinstance(node, yaml.SequenceNode):
        value = loader.construct_sequence(node, deep=True)
    else:
        value = loader.construct_scalar(node)
    return _Tagged(suffix, value)


_TagKeepingLoader.add_multi_constructor("!", _construct_tagged)


def load_typed_file(schema: type, path: str | os.PathLike, *, what: str = "settings") -> Any:
    """Load a YAML file into a dataclass `schema` (every field defaulted) with the same
    checks as a scenario: a missing file, malformed YAML, an unknown or misspelt key or a
    value of the wrong type raise ScenarioError naming the file and the key."""
    file = Path(path)
    if not file.is_file():
        problem = f"no such {what} file" if not file.exists() else "expected a file, found a folder"
        raise ScenarioError("file", problem, path=file)
    text = file.read_text(encoding="utf-8")
    check_document(text, where=file, schema=schema)
    try:
        return yaml_load_typed(schema=schema, data=text, defaults=schema())
    except yaml.YAMLError as err:
        raise yaml_error(err, file) from None
    except (RuntimeError, ValueError, TypeError) as err:
        raise ScenarioError("document", f"cannot load the {what}: {err}", path=file) from None


def check_document(text: str, *, where: str | os.PathLike, schema: type) -> Any:
    """The YAML document `text` as plain data, its keys and values checked against `schema`."""
    try:
        document = yaml.load(text, Loader=_TagKeepingLoader)
    except yaml.YAMLError as err:
        raise yaml_error(err, where) from None
    if document is None:
        return {}
    if not isinstance(document, dict):
        raise ScenarioError("document", f"expected a mapping of {schema.__name__} keys, got "
                            f"{type(document).__name__}", path=where)
    _check_node(document, schema, "", where)
    return document


def _fields_of(schema: Any) -> dict[str, Any] | None:
    if dc.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dc.fields(schema)}
    fields = getattr(schema, "__fields__", None)
    if fields is not None:
        return {f.name: f.type for f in fields}
    return None


def _check_node(node: Any, schema: Any, path: str, where: str | os.PathLike) -> None:
    if isinstance(node, _Tagged):
        options = typing.get_args(schema) if typing.get_origin(schema) is typing.Union else (schema,)
        chosen = [t for t in options if getattr(t, "__name__", None) == node.tag]
        if chosen:
            _check_node(node.value, chosen[0], path, where)
        return
    origin = typing.get_origin(schema)
    if origin is typing.Union:
        options = [t for t in typing.get_args(schema) if t is not type(None)]
        if node is not None and len(options) == 1:
            _check_node(node, options[0], path, where)
        elif isinstance(node, dict):
            # An untagged mapping selects the variant's first alternative.
            _check_node(node, options[0], path, where)
        return
    if origin is list:
        if not isinstance(node, list):
            raise ScenarioError(path or "document", f"expected a list, got {_describe(node)}", path=where)
        (item,) = typing.get_args(schema)
        for i, value in enumerate(node):
            _check_node(value, item, f"{path}[{i}]", where)
        return
    if origin is dict:
        if not isinstance(node, dict):
            raise ScenarioError(path or "document", f"expected a mapping, got {_describe(node)}", path=where)
        _, item = typing.get_args(schema)
        for key, value in node.items():
            _check_node(value, item, f"{path}.{key}" if path else str(key), where)
        return
    if schema in (float, int):
        if isinstance(node, bool) or not isinstance(node, (int, float)) or (schema is int and isinstance(node, float)):
            raise ScenarioError(path, f"expected {'an integer' if schema is int else 'a number'}, got "
                                f"{_describe(node)}", path=where)
        return
    if schema is str:
        if not isinstance(node, str):
            raise ScenarioError(path, f"expected a string, got {_describe(node)}", path=where)
        return
    if schema is bool:
        if not isinstance(node, bool):
            raise ScenarioError(path, f"expected true or false, got {_describe(node)}", path=where)
        return
    fields = _fields_of(schema)
    if fields is None:
        return
    if not isinstance(node, dict):
        raise ScenarioError(path or "document", f"expected a mapping with keys {', '.join(fields)}, got "
                            f"{_describe(node)}", path=where)
    for key, value in node.items():
        full = f"{path}.{key}" if path else str(key)
        if key not in fields:
            close = difflib.get_close_matches(str(key), list(fields), n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ScenarioError(full, f"unknown key; {hint}valid keys here: {', '.join(fields)}", path=where)
        _check_node(value, fields[key], full, where)


def _describe(node: Any) -> str:
    text = repr(node.value if isinstance(node, _Tagged) else node)
    return text if len(text) <= 50 else text[:47] + "..."
