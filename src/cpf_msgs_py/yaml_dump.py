"""`ros2 topic echo`-shaped output of any ROS 2 message, without rosidl_runtime_py (the PyPI
wheels ship none): what `ros2 topic echo` uses of rosidl_runtime_py.convert, from each
message class's field list alone. Its rules and one deliberate difference:
docs/interfaces.md, "Echo output".
"""
from __future__ import annotations

import array
import importlib
import sys
from collections import OrderedDict
from typing import Any

import numpy
import yaml

__all__ = ["MessageTypeError", "get_message_class", "message_to_ordereddict", "message_to_yaml",
           "message_to_csv"]


class MessageTypeError(ValueError):
    """A message type name that is malformed or cannot be imported."""


def get_message_class(type_name: str):
    """The Python class of a message type given as 'pkg/msg/Type' or 'pkg/Type'.

    Raises MessageTypeError (a ValueError) naming the type when the name is malformed, the
    package is not installed, or it has no such message.
    """
    parts = [p for p in type_name.strip().split("/")]
    if len(parts) == 2:
        pkg, iface, name = parts[0], "msg", parts[1]
    elif len(parts) == 3:
        pkg, iface, name = parts
    else:
        raise MessageTypeError(
            f"message type {type_name!r} is not of the form pkg/msg/Type or pkg/Type")
    if not (pkg and iface and name) or not all(p.isidentifier() for p in (pkg, iface, name)):
        raise MessageTypeError(
            f"message type {type_name!r} is not of the form pkg/msg/Type or pkg/Type")
    try:
        module = importlib.import_module(f"{pkg}.{iface}")
    except ImportError as e:
        raise MessageTypeError(
            f"message type {pkg}/{iface}/{name} is not available: cannot import "
            f"{pkg}.{iface} ({e})") from e
    try:
        cls = getattr(module, name)
    except AttributeError:
        raise MessageTypeError(
            f"message type {pkg}/{iface}/{name} is not available: package {pkg} has no "
            f"{iface} {name!r}") from None
    if not hasattr(cls, "get_fields_and_field_types"):
        raise MessageTypeError(f"{pkg}/{iface}/{name} is not a message type")
    return cls


def _type_name(value_type) -> str:
    from rosidl_parser import definition as d  # lazy: no ROS at import

    if isinstance(value_type, d.BasicType):
        return value_type.typename
    if isinstance(value_type, d.AbstractString):
        return "string"
    if isinstance(value_type, d.AbstractWString):
        return "wstring"
    if isinstance(value_type, d.NamedType):
        return value_type.name
    if isinstance(value_type, d.NamespacedType):
        return "/".join(value_type.namespaced_name())
    return "unknown"


def _abbreviate_array(value, field_type) -> str:
    from rosidl_parser import definition as d  # lazy: no ROS at import

    name = _type_name(field_type.value_type)
    if isinstance(field_type, d.Array):
        return f"<array type: {name}[{field_type.size}]>"
    if isinstance(field_type, d.BoundedSequence):
        return f"<sequence type: {name}[{field_type.maximum_size}], length: {len(value)}>"
    if isinstance(field_type, d.UnboundedSequence):
        return f"<sequence type: {name}, length: {len(value)}>"
    return "unknown"


def _convert_value(value, *, field_type=None, truncate_length=None, no_arr=False,
                   no_str=False):
    if isinstance(value, bytes):
        if truncate_length is not None and len(value) > truncate_length:
            value = "".join(chr(c) for c in value[:truncate_length]) + "..."
        else:
            value = "".join(chr(c) for c in value)
    elif isinstance(value, str):
        if no_str:
            value = f"<string length: <{len(value)}>>"
        elif truncate_length is not None and len(value) > truncate_length:
            value = value[:truncate_length] + "..."
    elif isinstance(value, (list, tuple, array.array, numpy.ndarray)):
        typename = tuple if isinstance(value, tuple) else list
        if no_arr and field_type is not None:
            value = _abbreviate_array(value, field_type)
        elif truncate_length is not None and len(value) > truncate_length:
            value = typename(
                [_convert_value(v, truncate_length=truncate_length, no_arr=no_arr,
                                no_str=no_str) for v in value[:truncate_length]] + ["..."])
        else:
            value = typename(
                [_convert_value(v, truncate_length=truncate_length, no_arr=no_arr,
                                no_str=no_str) for v in value])
    elif isinstance(value, dict):
        new_value = OrderedDict() if isinstance(value, OrderedDict) else {}
        for k, v in value.items():
            new_value[_convert_value(k)] = _convert_value(
                v, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str)
        value = new_value
    elif isinstance(value, numpy.number):
        value = value.item()
    elif isinstance(value, numpy.bool_):
        value = bool(value)
    elif not isinstance(value, (bool, float, int)):
        # neither a collection nor a primitive: a nested message
        value = message_to_ordereddict(value, truncate_length=truncate_length, no_arr=no_arr,
                                       no_str=no_str)
    return value


def message_to_ordereddict(msg: Any, truncate_length: int | None = None, no_arr: bool = False,
                           no_str: bool = False) -> OrderedDict:
    """A message as an OrderedDict of plain Python values, fields in .msg order."""
    d = OrderedDict()
    for field_name, field_type in zip(msg.get_fields_and_field_types().keys(), msg.SLOT_TYPES,
                                      strict=True):
        d[field_name] = _convert_value(getattr(msg, field_name, None), field_type=field_type,
                                       truncate_length=truncate_length, no_arr=no_arr,
                                       no_str=no_str)
    return d


class _Dumper(yaml.Dumper):
    """PyYAML's default Dumper (as ros2cli uses) plus order-preserving OrderedDicts."""


def _represent_ordereddict(dumper, data):
    items = [(dumper.represent_data(k), dumper.represent_data(v)) for k, v in data.items()]
    return yaml.nodes.MappingNode("tag:yaml.org,2002:map", items)


_Dumper.add_representer(OrderedDict, _represent_ordereddict)


def message_to_yaml(msg: Any, truncate_length: int | None = None, no_arr: bool = False,
                    no_str: bool = False, flow_style: bool = False) -> str:
    """The YAML text `ros2 topic echo` prints for `msg` (without the '---' separator)."""
    return yaml.dump(
        message_to_ordereddict(msg, truncate_length=truncate_length, no_arr=no_arr,
                               no_str=no_str),
        Dumper=_Dumper, allow_unicode=True, width=sys.maxsize, default_flow_style=flow_style)


def message_to_csv(msg: Any, truncate_length: int | None = None, no_arr: bool = False,
                   no_str: bool = False) -> str:
    """The line `ros2 topic echo --csv` prints for `msg`: every leaf value, comma separated."""

    def to_string(val, field_type=None) -> str:
        r = ""
        if isinstance(val, (list, tuple, array.array, numpy.ndarray)):
            if no_arr and field_type is not None:
                r = _abbreviate_array(val, field_type)
            else:
                for i, v in enumerate(val):
                    if r:
                        r += ","
                    if truncate_length is not None and i >= truncate_length:
                        r += "..."
                        break
                    r += to_string(v)
        elif isinstance(val, (bool, bytes, float, int, str, numpy.number, numpy.bool_)):
            if no_str and isinstance(val, str):
                val = f"<string length: <{len(val)}>>"
            elif isinstance(val, (bytes, str)):
                if truncate_length is not None and len(val) > truncate_length:
                    val = val[:truncate_length]
                    val += b"..." if isinstance(val, bytes) else "..."
            r = str(val)
        else:
            r = message_to_csv(val, truncate_length=truncate_length, no_arr=no_arr,
                               no_str=no_str)
        return r

    result = ""
    for field_name, field_type in zip(msg.get_fields_and_field_types().keys(), msg.SLOT_TYPES,
                                      strict=True):
        if result:
            result += ","
        result += to_string(getattr(msg, field_name), field_type)
    return result
