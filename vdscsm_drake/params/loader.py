"""Loading parameters in layers: the defaults, a YAML file, YAML overrides, ``KEY=VALUE``.

Drake's ``yaml_load_typed`` reads every layer into ``Params``: it knows the schema, and
refuses unknown keys, tags that name no class of a field, and values of the wrong type.
This module adds what it lacks:

- a strict first read of the text (``_StrictLoader``): a key given twice, anchors and
  aliases (an alias bomb expands without bound), more than ``MAX_NESTING`` levels, keys that
  are not plain names and integers of more than ``MAX_INTEGER_DIGITS`` digits are refused
  with the line they are on;
- when Drake refuses a layer, the key it refused, found by loading smaller and smaller parts
  of that layer with Drake itself (``_refused``), and its message said in the terms of the
  scenario: the key path, the line, the value and what the field takes.
"""

from __future__ import annotations

import dataclasses
import os
import stat
import types
import typing
from collections.abc import Sequence
from pathlib import Path

import yaml

from vdscsm_drake.errors import InputError
from vdscsm_drake.params.domains import validate_params
from vdscsm_drake.params.root import Params

# What a scenario (a file or an override) may be: a few kilobytes, a few levels deep.
MAX_SCENARIO_BYTES = 256 * 1024
MAX_NESTING = 16
MAX_INTEGER_DIGITS = 20


def load_params(
    *,
    scenario_file: Path | str | None = None,
    overrides: Sequence[str] = (),
    assignments: Sequence[str] = (),
) -> Params:
    """Returns validated parameters: defaults, then ``scenario_file``, then ``overrides``,
    then ``assignments``.

    Args:
        scenario_file: a YAML file with any subset of the fields of ``Params``.
        overrides: YAML texts applied in order, e.g. ``"chain: {num_segments: 3}"``.
        assignments: the CLI's ``--set KEY=VALUE`` in order, e.g. ``"unit.radius_m=0.05"``
            (VALUE is YAML); a message about one quotes it as it was typed.

    A key given twice in one mapping is an error.

    Raises:
        InputError: an unreadable file, an unknown or repeated key, a wrong type, or a value
            outside its domain; the message names the key, the value and the valid range.
    """
    for name, texts in (("overrides", overrides), ("assignments", assignments)):
        if isinstance(texts, str | bytes | dict) or not all(isinstance(t, str) for t in texts):
            raise TypeError(f"{name} must be a sequence of strings")
    layers: list[tuple[str, yaml.Node | None]] = []
    if scenario_file is not None:
        path = Path(scenario_file)
        layers.append((str(path), _compose(_read_scenario(path), source=str(path))))
    for text in overrides:
        source = f"override {_shown(text)}"
        _check_size(text, source=source)
        node = _compose(text, source=source)
        if not isinstance(node, yaml.MappingNode | type(None)) and "=" in text:
            raise InputError(
                f"{source}: overrides are YAML mappings; for KEY=VALUE use assignments"
            )
        layers.append((source, node))
    for assignment in assignments:
        source = f"--set {_shown(assignment)[1:-1]}"
        _check_size(assignment, source=source)
        node = _assignment_node(assignment, source=source)
        layers.append((source, node))
    params = Params()
    for source, node in layers:
        if node is None:
            continue
        if not isinstance(node, yaml.MappingNode):
            raise InputError(f"{source}: the top level must be a mapping, got {_value(node)}")
        # A line number helps in a file or a YAML text, not in one KEY=VALUE.
        lines = not source.startswith("--set")
        params = _load_layer(node, defaults=params, source=source, lines=lines)
    validate_params(params)
    return params


def dump_params(params: Params) -> str:
    """Returns the fully resolved parameters as YAML text that ``load_params`` reads back.
    Every field that takes several classes names its class with a tag (``bus: !CanDriver``;
    Drake's dumper leaves out the tag of a union's first class)."""
    from pydrake.common.yaml import yaml_dump_typed

    node = yaml.compose(yaml_dump_typed(params))
    _tag_unions(node, Params)
    return yaml.serialize(node)


def _tag_unions(node: yaml.Node, schema: object) -> None:
    """Tags every untagged mapping of ``node`` whose field takes several classes with the
    first of them, the class Drake's dumper leaves untagged."""
    if isinstance(node, yaml.SequenceNode):
        (item,) = typing.get_args(schema) or (None,)
        for value in node.value:
            _tag_unions(value, item)
        return
    classes = _classes(schema)
    if not isinstance(node, yaml.MappingNode) or not classes:
        return
    if len(classes) > 1 and not node.tag.startswith("!"):
        node.tag = f"!{classes[0].__name__}"
    named = [c for c in classes if node.tag == f"!{c.__name__}"] or classes[:1]
    hints = typing.get_type_hints(named[0])
    for key, value in node.value:
        _tag_unions(value, hints.get(key.value))


def _read_scenario(path: Path) -> str:
    """The text of a scenario file: a regular file (never a FIFO or a device, which could
    block or never end) of at most ``MAX_SCENARIO_BYTES``, in UTF-8."""
    try:
        descriptor = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as error:
        raise InputError(f"scenario file {path}: {error.strerror}") from error
    if not stat.S_ISREG(os.fstat(descriptor).st_mode):
        os.close(descriptor)
        raise InputError(f"scenario file {path}: not a regular file")
    with os.fdopen(descriptor, "rb") as file:
        try:
            data = file.read(MAX_SCENARIO_BYTES + 1)
        except OSError as error:
            raise InputError(f"scenario file {path}: {error.strerror}") from error
    if len(data) > MAX_SCENARIO_BYTES:
        raise InputError(
            f"scenario file {path}: larger than {MAX_SCENARIO_BYTES // 1024} KiB (a scenario"
            " is a few kilobytes)"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise InputError(f"scenario file {path}: not UTF-8 text ({error.reason})") from error


def _check_size(text: str, *, source: str) -> None:
    if len(text) > MAX_SCENARIO_BYTES:
        raise InputError(f"{source}: {len(text)} characters, at most {MAX_SCENARIO_BYTES} are read")


def _assignment_node(assignment: str, *, source: str) -> yaml.Node:
    """``KEY=VALUE`` (``unit.radius_m=0.05``) as the mapping ``{unit: {radius_m: 0.05}}``."""
    key, sep, value = assignment.partition("=")
    if not sep or not key.strip():
        raise InputError(f"{source}: expected KEY=VALUE, e.g. unit.radius_m=0.05")
    node = _compose(value, source=source) or yaml.ScalarNode("tag:yaml.org,2002:null", "")
    for part in reversed(key.strip().split(".")):
        node = yaml.MappingNode("tag:yaml.org,2002:map", [(_key(part), node)])
    return node


def _key(name: str) -> yaml.ScalarNode:
    return yaml.ScalarNode("tag:yaml.org,2002:str", name)


class _StrictLoader(yaml.SafeLoader):
    """Refuses repeated keys, keys that are not plain names, anchors and aliases, more than
    ``MAX_NESTING`` levels and integers of more than ``MAX_INTEGER_DIGITS`` digits."""

    def compose_node(self, parent, index):  # type: ignore[no-untyped-def]
        event = self.peek_event()
        line = event.start_mark.line + 1
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None):
            raise InputError(f"line {line}: YAML anchors and aliases are not accepted")
        self._depth = getattr(self, "_depth", 0) + 1
        try:
            if self._depth > MAX_NESTING:
                raise InputError(f"line {line}: nested deeper than {MAX_NESTING} levels")
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if isinstance(node, yaml.ScalarNode) and node.tag.startswith("!") and not node.value:
            # ``!SimulatedDrivers`` alone, as ``--set hardware.bus=!SimulatedDrivers``: the
            # class with its defaults.
            node = yaml.MappingNode(node.tag, [], node.start_mark, node.end_mark, True)
        if isinstance(node, yaml.MappingNode):
            _check_keys(node)
        elif isinstance(node, yaml.ScalarNode) and node.tag == "tag:yaml.org,2002:int":
            digits = len(node.value.lstrip("+-").replace("_", ""))  # in any base, 0x.. too
            if digits > MAX_INTEGER_DIGITS:
                raise InputError(
                    f"line {line}: an integer of {digits} digits (at most {MAX_INTEGER_DIGITS})"
                )
        return node


def _check_keys(node: yaml.MappingNode) -> None:
    seen: set[str] = set()
    for key, _ in node.value:
        line = key.start_mark.line + 1
        if not isinstance(key, yaml.ScalarNode) or key.tag.startswith("!"):
            raise InputError(
                f"line {line}: a key must be a plain name, not a collection or a tagged value"
            )
        if key.value in seen:
            raise InputError(f"line {line}: the key {key.value!r} is given twice")
        seen.add(key.value)


def _compose(text: str, *, source: str) -> yaml.Node | None:
    """The node tree of ``text``, read strictly; None for an empty document."""
    try:
        return yaml.compose(text, Loader=_StrictLoader)
    except InputError as error:
        raise InputError(f"{source}: {error}") from None
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        raise InputError(f"{source}: not valid YAML: {where}{error.problem}") from error
    except yaml.YAMLError as error:  # one line: the reader's messages span several
        raise InputError(f"{source}: not valid YAML: {' '.join(str(error).split())}") from error


def _load_layer(node: yaml.MappingNode, *, defaults: Params, source: str, lines: bool) -> Params:
    """``defaults`` with the layer ``node`` applied by Drake's loader, or InputError."""
    from pydrake.common.yaml import yaml_load_typed

    try:
        return yaml_load_typed(schema=Params, data=yaml.serialize(node), defaults=defaults)
    except Exception as error:  # Drake's loader raises many types
        refusal = _refused(node, defaults)
        mark = refusal.node.start_mark
        line = f"line {mark.line + 1}: " if lines and mark is not None else ""
        raise InputError(f"{source}: {line}{refusal.message(error)}") from None


def _drake_accepts(document: yaml.Node, defaults: Params) -> bool:
    from pydrake.common.yaml import yaml_load_typed

    try:
        yaml_load_typed(schema=Params, data=yaml.serialize(document), defaults=defaults)
    except Exception:
        return False
    return True


@dataclasses.dataclass(frozen=True)
class _Refusal:
    """The node Drake refused, its key path, the type its field takes (None: no such
    field) and the keys of the mapping that holds it."""

    path: str
    node: yaml.Node
    schema: object
    keys: Sequence[str]

    def message(self, error: Exception) -> str:
        where, node, classes = self.path or "the top level", self.node, _classes(self.schema)
        if self.schema is None:
            return f"unknown key '{self.path}' (valid keys here: {', '.join(self.keys)})"
        if node.tag.startswith("!") and not isinstance(node, yaml.MappingNode):
            return f"the tag {node.tag} must be followed by a mapping"
        if classes and node.tag.startswith("!"):
            if len(classes) > 1:
                tags = ", ".join(f"!{c.__name__}" for c in classes)
                return f"{where} has the tag {node.tag}: expected one of {tags}"
            return (
                f"{where} has the tag {node.tag}: a tag only chooses the class of a field that"
                " takes several, such as hardware.bus"
            )
        if classes and not isinstance(node, yaml.MappingNode):
            return f"{where} must be a mapping, got {_value(node)}"
        if not classes:
            return (
                f"{where} = {_value(node)} has the wrong type: expected {_type_name(self.schema)}"
            )
        return f"{where}: Drake's YAML loader refused it ({_shown(' '.join(str(error).split()))})"


def _refused(root: yaml.MappingNode, defaults: Params) -> _Refusal:
    """Where Drake refuses ``root``: from the root down, the first child whose document
    alone (its parents each holding just it) Drake refuses, until a mapping that Drake
    refuses even empty, a value of a field that takes no mapping or list, or a leaf."""
    path, node, schema, keys = "", root, Params, ()
    around = lambda inner: inner  # noqa: E731 (the document around ``node``)
    while True:
        if isinstance(node, yaml.MappingNode) and (classes := _classes(schema)):
            if node is not root and not _drake_accepts(around(_holding(node, [])), defaults):
                break
            named = [c for c in classes if node.tag == f"!{c.__name__}"] or classes[:1]
            hints = typing.get_type_hints(named[0])
            for key, value in node.value:
                inner = _inside(around, node, key)
                if not _drake_accepts(inner(value), defaults):
                    path = f"{path}.{key.value}" if path else key.value
                    node, schema, keys, around = value, hints.get(key.value), list(hints), inner
                    break
            else:
                break
        elif isinstance(node, yaml.SequenceNode) and typing.get_origin(schema) is list:
            (item,) = typing.get_args(schema)
            for index, value in enumerate(node.value):
                inner = _inside(around, node, None)
                if not _drake_accepts(inner(value), defaults):
                    path, node, schema, around = f"{path}[{index}]", value, item, inner
                    break
            else:
                break
        else:
            break
    return _Refusal(path=path, node=node, schema=schema, keys=keys)


def _inside(around, node: yaml.Node, key: yaml.Node | None):  # type: ignore[no-untyped-def]
    """The document around one child of ``node``: ``node`` holding that child alone (under
    ``key`` in a mapping)."""
    return lambda child: around(_holding(node, [(key, child)] if key is not None else [child]))


def _holding(node: yaml.Node, value: list) -> yaml.Node:
    return type(node)(node.tag, value, flow_style=True)


def _classes(schema: object) -> list[type]:
    """The dataclasses a field takes: [itself], the members of a union of them, or []."""
    if dataclasses.is_dataclass(schema):
        return [schema]  # type: ignore[list-item]
    if isinstance(schema, types.UnionType) or typing.get_origin(schema) is typing.Union:
        return [option for option in typing.get_args(schema) if dataclasses.is_dataclass(option)]
    return []


def _value(node: yaml.Node) -> str:
    """A node's value as a message shows it."""
    try:
        return _shown(yaml.safe_load(yaml.serialize(node)))
    except yaml.YAMLError:
        return _shown(node.value if isinstance(node, yaml.ScalarNode) else node.tag)


def _shown(value: object) -> str:
    """A value as a message shows it: its repr, cut to a line."""
    text = repr(value)
    return text if len(text) <= 60 else f"{text[:57]}..."


def _type_name(schema: object) -> str:
    if typing.get_origin(schema) is list:
        return f"a list of {_type_name(typing.get_args(schema)[0]).removeprefix('a ')}s"
    names = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}
    return names.get(schema, str(schema))  # type: ignore[call-overload]
