"""Loading parameters in layers: the defaults, a YAML file, YAML overrides, ``KEY=VALUE``.

Drake's ``yaml_load_typed`` reads every layer into ``Params``: it knows the schema, and
refuses unknown keys and tags that name no class of a field. This module adds what it
lacks:

- a strict first read of the text (``_StrictLoader``): a key given twice, merge keys,
  anchors and aliases (an alias bomb expands without bound), more than ``MAX_NESTING``
  levels, keys that are not plain names and integers of more than ``MAX_INTEGER_DIGITS``
  digits are refused with the line they are on;
- the kind of every value (``_checked``): Drake's loader turns the string '0.05' into a
  number, iterates the string '0000' as a list and calls a field's first class with a
  scalar (``bus: 3``), so a value must be a plain number for a number field, a list for a
  list field, a mapping for a class; and a mapping without a tag for a field that takes
  several classes keeps the class the field has (a layer that sets ``hardware.bus.channel``
  does not turn the simulated drivers into a CAN bus);
- when Drake refuses a layer, the key it refused, found by loading smaller and smaller parts
  of that layer with Drake itself (``_refused``), and its message said in the terms of the
  scenario: the key path, the line of the key, the value and what the field takes.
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
    # (source, node, whether a line number helps: in a file or a YAML text, not in KEY=VALUE)
    layers: list[tuple[str, yaml.Node | None, bool]] = []
    if scenario_file is not None:
        path = Path(scenario_file)
        layers.append((str(path), _compose(_read_scenario(path), source=str(path)), True))
    for text in overrides:
        source = f"override {_shown(text)}"
        _check_size(text, source=source)
        node = _compose(text, source=source)
        if not isinstance(node, yaml.MappingNode | type(None)) and "=" in text:
            raise InputError(
                f"{source}: overrides are YAML mappings; for KEY=VALUE use assignments"
            )
        layers.append((source, node, True))
    for assignment in assignments:
        source = f"--set {_cut(assignment)}"
        _check_size(assignment, source=source)
        layers.append((source, _assignment_node(assignment, source=source), False))
    params = Params()
    for source, node, lines in layers:
        if node is None or _is_null(node):  # an empty document: nothing to apply
            continue
        try:
            _checked(node, schema=Params, current=params, path="", mark=node.start_mark)
        except _KindError as error:
            line = f"line {error.mark.line + 1}: " if lines and error.mark else ""
            raise InputError(f"{source}: {line}{error}") from None
        params = _load_layer(node, defaults=params, source=source, lines=lines)
    validate_params(params)
    return params


def dump_params(params: Params) -> str:
    """Returns the fully resolved parameters as YAML text that ``load_params`` reads back.
    Every field that takes several classes names its class with a tag (``bus: !CanDriver``;
    Drake's dumper leaves out the tag of a union's first class)."""
    from pydrake.common.yaml import yaml_dump_typed

    node = yaml.compose(yaml_dump_typed(params))
    _checked(node, schema=Params, current=params, path="", mark=None)
    return yaml.serialize(node)


class _KindError(InputError):
    """A value of the wrong kind, with the mark of its key."""

    def __init__(self, message: str, mark: yaml.Mark | None) -> None:
        super().__init__(message)
        self.mark = mark


_INT = "tag:yaml.org,2002:int"
_FLOAT = "tag:yaml.org,2002:float"
_STR = "tag:yaml.org,2002:str"
_BOOL = "tag:yaml.org,2002:bool"


def _checked(
    node: yaml.Node, *, schema: object, current: object, path: str, mark: yaml.Mark | None
) -> None:
    """Checks the kind of every value of ``node`` against the field it sets (``schema``,
    whose value so far is ``current``) and tags each untagged mapping of a field that takes
    several classes with the class of ``current``. Keys the schema does not know, and tags,
    are left to Drake's loader; ``mark`` is where the key of ``node`` is."""
    where = path or "the top level"
    classes = _classes(schema)
    if classes:
        if not isinstance(node, yaml.MappingNode):
            raise _KindError(f"{where} must be a mapping, got {_value(node)}", mark)
        if len(classes) > 1 and not node.tag.startswith("!"):
            kept = type(current) if type(current) in classes else classes[0]
            node.tag = f"!{kept.__name__}"
        named = [c for c in classes if node.tag in (f"!{c.__name__}", "tag:yaml.org,2002:map")]
        if len(named) != 1:
            return  # a tag that names no class of the field: Drake says so
        hints = typing.get_type_hints(named[0])
        for key, value in node.value:
            if key.value in hints:
                _checked(
                    value,
                    schema=hints[key.value],
                    current=getattr(current, key.value, None),
                    path=f"{path}.{key.value}" if path else key.value,
                    mark=key.start_mark,
                )
    elif typing.get_origin(schema) is list:
        if not isinstance(node, yaml.SequenceNode):
            raise _KindError(f"{where} = {_value(node)} must be a list", mark)
        (item,) = typing.get_args(schema)
        before = current if isinstance(current, list) else []
        for index, value in enumerate(node.value):
            _checked(
                value,
                schema=item,
                current=before[index] if index < len(before) else None,
                path=f"{path}[{index}]",
                mark=value.start_mark,
            )
    elif not _scalar_fits(node, schema):
        raise _KindError(
            f"{where} = {_value(node)} has the wrong type: expected {_type_name(schema)}", mark
        )


def _scalar_fits(node: yaml.Node, schema: object) -> bool:
    """A plain number for a number field (an integer for an integer field), true or false
    for a flag, a string for a string field."""
    if not isinstance(node, yaml.ScalarNode):
        return False
    if schema is str:
        return node.tag == _STR
    if schema is bool:
        return node.tag == _BOOL
    if node.style is not None or node.tag not in (_INT, _FLOAT, _STR):
        return False  # quoted, or true/false/null
    if schema is int:
        return node.tag == _INT
    # YAML 1.1 reads 3e4 as a string; it is a number.
    return schema is float and (node.tag != _STR or _is_number(node.value))


def _is_number(text: str) -> bool:
    try:
        float(text.replace("_", ""))
    except ValueError:
        return False
    return True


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
        if key.tag == "tag:yaml.org,2002:merge":
            raise InputError(f"line {line}: merge keys (<<) are not accepted")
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
        mark = refusal.mark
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
    """The node Drake refused, its key path, where its key is, the type its field takes
    (None: no such field) and the keys of the mapping that holds it."""

    path: str
    node: yaml.Node
    mark: yaml.Mark | None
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
    path, node, mark, schema, keys = "", root, root.start_mark, Params, ()
    around = lambda inner: inner  # noqa: E731 (the document around ``node``)
    while True:
        if isinstance(node, yaml.MappingNode) and (classes := _classes(schema)):
            if node is not root and not _drake_accepts(around(_holding(node, [])), defaults):
                break
            named = [c for c in classes if node.tag == f"!{c.__name__}"] or classes[:1]
            hints = typing.get_type_hints(named[0])
            for key, value in node.value:
                inner = _inside(around, node, key)
                # A mapping of one key: its document alone is the one Drake refused.
                if len(node.value) == 1 or not _drake_accepts(inner(value), defaults):
                    path = f"{path}.{key.value}" if path else key.value
                    node, mark, around = value, key.start_mark, inner
                    schema, keys = hints.get(key.value), list(hints)
                    break
            else:
                break
        elif isinstance(node, yaml.SequenceNode) and typing.get_origin(schema) is list:
            # The items are independent: halve the list to the first one Drake refuses.
            items = list(enumerate(node.value))
            while len(items) > 1:
                half = items[: len(items) // 2]
                held = around(_holding(node, [value for _, value in half]))
                items = half if not _drake_accepts(held, defaults) else items[len(half) :]
            (index, value), inner = items[0], _inside(around, node, None)
            if len(node.value) > 1 and _drake_accepts(inner(value), defaults):
                break
            (schema,) = typing.get_args(schema)
            path, node, mark, around = f"{path}[{index}]", value, value.start_mark, inner
        else:
            break
    return _Refusal(path=path, node=node, mark=mark, schema=schema, keys=keys)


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


def _is_null(node: yaml.Node) -> bool:
    return isinstance(node, yaml.ScalarNode) and node.tag == "tag:yaml.org,2002:null"


def _value(node: yaml.Node) -> str:
    """A node's value as a message shows it."""
    if _is_null(node):
        return "nothing"
    if isinstance(node, yaml.ScalarNode) and node.style is None and _is_number(node.value):
        return _cut(node.value)  # as written: 1e6, not '1e6'
    try:
        return _shown(yaml.safe_load(yaml.serialize(node)))
    except yaml.YAMLError:
        return _shown(node.value if isinstance(node, yaml.ScalarNode) else node.tag)


def _shown(value: object) -> str:
    """A value as a message shows it: its repr, cut to a line."""
    return _cut(repr(value))


def _cut(text: str) -> str:
    """``text`` cut to fit in a line of a message."""
    return text if len(text) <= 60 else f"{text[:57]}..."


def _type_name(schema: object) -> str:
    if _classes(schema):
        return "a mapping"
    if typing.get_origin(schema) is list:
        return f"a list of {_type_name(typing.get_args(schema)[0]).removeprefix('a ')}s"
    names = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}
    return names.get(schema, str(schema))  # type: ignore[call-overload]
