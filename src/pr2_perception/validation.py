"""Typed input, checked one way.

Every typed input of the project (pipeline and feature configs, world files, pick lists, dropboxes, node
parameters, dynamic_reconfigure updates, the arrays of .npz files) goes through this module, so a bad value always
gives one of the project's own InputError types with a message of one shape::

    <file>: voxel_grid.leaf_size_m = -0.01: must be > 0

A config is a frozen dataclass that mixes in ``Checked``: its fields' annotations give the types, ``spec()`` adds
bounds and choices, ``check()`` adds rules across fields. Instances are checked (and their values normalised: an
int becomes a float where a float is declared) when they are made, whether from code or from a mapping
(``from_dict``), so an invalid config cannot exist. Types are strict: a bool is not a number, 2.9 or "2" is not
a whole number, NaN and infinity are not numbers.
"""
import dataclasses
import numbers
import math
import typing
from collections.abc import Mapping

import numpy as np

_MISSING = dataclasses.MISSING


class InputError(ValueError):
    """Base of the project's input errors: the message names where (file, key), the value and what is wrong."""


def bad_value(error, key, value, why):
    """The error for one value, in the project's one message shape: `key = value: why`."""
    return error(f"{key} = {value!r}: {why}")


def require(ok, key, value, why, error=InputError):
    if not ok:
        raise bad_value(error, key, value, why)


def spec(default=_MISSING, *, gt=None, ge=None, lt=None, le=None, choices=None, nonempty=False, doc=""):
    """A dataclass field with checks, e.g. ``leaf_size_m: float = spec(0.01, gt=0)``; `doc` describes it (used
    for dynamic_reconfigure descriptions and --help texts)."""
    checks = {k: v for k, v in (("gt", gt), ("ge", ge), ("lt", lt), ("le", le), ("choices", choices),
                                ("nonempty", nonempty))
              if v is not None and v is not False}  # not `v in (None, False)`: that drops 0 (0 == False)
    return dataclasses.field(default=default, metadata={"checks": checks, "doc": doc})


# --- scalars ---

def is_number(value):
    """A finite real number that is not a bool (numpy scalars included)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)) and math.isfinite(value)


def as_bool(value, key, error=InputError):
    if not isinstance(value, (bool, np.bool_)):
        raise bad_value(error, key, value, "expected true or false")
    return bool(value)


def as_int(value, key, error=InputError):
    if not isinstance(value, numbers.Integral) or isinstance(value, (bool, np.bool_)):
        raise bad_value(error, key, value, "expected a whole number")
    return int(value)


def as_float(value, key, error=InputError):
    if not is_number(value):
        raise bad_value(error, key, value, "expected a finite number")
    return float(value)


def as_str(value, key, error=InputError):
    if not isinstance(value, str):
        raise bad_value(error, key, value, "expected a string")
    return value


_SCALARS = {bool: as_bool, int: as_int, float: as_float, str: as_str}


def _apply_checks(value, key, checks, error):
    for name, symbol, ok in (("gt", ">", lambda v, x: v > x), ("ge", ">=", lambda v, x: v >= x),
                             ("lt", "<", lambda v, x: v < x), ("le", "<=", lambda v, x: v <= x)):
        limit = checks.get(name)
        if limit is not None and not ok(value, limit):
            raise bad_value(error, key, value, f"must be {symbol} {limit}")
    choices = checks.get("choices")
    if choices is not None and value not in choices:
        raise bad_value(error, key, value, f"must be one of {', '.join(map(str, choices))}")
    if checks.get("nonempty") and (len(value) == 0 or (isinstance(value, str) and not value.strip())):
        raise bad_value(error, key, value, "must not be empty")
    return value


def coerce(hint, value, key, error=InputError, checks=None):
    """`value` as the annotated type `hint` (bool, int, float, str, Optional[...], Tuple[...], a Checked dataclass),
    with `checks` (see spec) applied; raises `error` naming `key`."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Union:
        if value is None and type(None) in args:
            return None
        hint = next(a for a in args if a is not type(None))
        return coerce(hint, value, key, error, checks)
    if origin is tuple:
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (list, tuple, np.ndarray)):
            raise bad_value(error, key, value, "expected a list")
        items = list(value)
        if len(args) == 2 and args[1] is Ellipsis:
            item_hints = [args[0]] * len(items)
        else:
            if len(items) != len(args):
                raise bad_value(error, key, value, f"expected a list of {len(args)} values")
            item_hints = list(args)
        out = tuple(coerce(h, v, f"{key}[{i}]", error) for i, (h, v) in enumerate(zip(item_hints, items)))
        return _apply_checks(out, key, checks or {}, error)
    if isinstance(hint, type) and issubclass(hint, Checked):
        if isinstance(value, hint):
            return value
        return hint.from_dict(value, key)
    if hint in _SCALARS:
        return _apply_checks(_SCALARS[hint](value, key, error), key, checks or {}, error)
    return value  # a type this module does not check (the dataclass says why it is free-form)


_HINTS = {}


def _hints(cls):
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


class Checked:
    """Mixin for frozen dataclasses: fields are checked and normalised at construction, then ``check()`` (rules
    across fields; raise with require(..., error=self.error)). ``error`` is the InputError subclass raised."""

    error = InputError

    def __post_init__(self):
        hints = _hints(type(self))
        for f in dataclasses.fields(self):
            value = coerce(hints[f.name], getattr(self, f.name), f.name, self.error, f.metadata.get("checks"))
            object.__setattr__(self, f.name, value)
        self.check()

    def check(self):
        """Rules across fields (e.g. min < max); raise self.error naming the first field involved."""

    @classmethod
    def from_dict(cls, data, key="", complete=False):
        """From a mapping (parsed YAML, rosparams): unknown keys refused, missing keys keep their defaults (with
        `complete`, every field must be given; fields without a default always must). `key` prefixes every name
        in messages ("voxel_grid" -> "voxel_grid.leaf_size_m")."""
        prefix = key if key.endswith(("~", "/")) or not key else f"{key}."
        if not isinstance(data, Mapping):
            raise cls.error(f"{key or cls.__name__}: expected a mapping, got {data!r}")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(data) - set(names), key=str)
        if unknown:
            raise cls.error(f"unknown key {prefix}{unknown[0]} (known: {', '.join(names)})")
        hints, kwargs = _hints(cls), {}
        for f in dataclasses.fields(cls):
            if f.name in data:
                kwargs[f.name] = coerce(hints[f.name], data[f.name], prefix + f.name, cls.error,
                                        f.metadata.get("checks"))
            elif complete or (f.default is _MISSING and f.default_factory is _MISSING):
                raise cls.error(f"{prefix}{f.name} is required")
        try:
            return cls(**kwargs)
        except cls.error as exc:  # check(): name the fields with the prefix
            if not prefix:
                raise
            raise cls.error(prefix + str(exc)) from None

    def to_dict(self):
        """Plain values (tuples as lists), as YAML or JSON would hold them."""
        return _plain(dataclasses.asdict(self))


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def field_docs(cls):
    """name -> the spec(doc=...) text of each field of a dataclass."""
    return {f.name: f.metadata.get("doc", "") for f in dataclasses.fields(cls)}


def field_checks(cls):
    """name -> the spec() checks of each field of a dataclass."""
    return {f.name: dict(f.metadata.get("checks", {})) for f in dataclasses.fields(cls)}


# --- arrays of a file (.npz) ---

def check_arrays(arrays, schema, where, error=InputError):
    """Every array of `schema` (name -> (dtype or "unicode", ndim)) is present with that dtype and rank, and no
    other; raises `error` naming the file `where` and the array."""
    missing = sorted(set(schema) - set(arrays))
    extra = sorted(set(arrays) - set(schema))
    if missing or extra:
        raise error(f"{where}: missing arrays {missing} / unexpected arrays {extra}")
    for name, (dtype, ndim) in schema.items():
        array = arrays[name]
        ok = isinstance(array, np.ndarray) and array.ndim == ndim and (
            array.dtype.kind == "U" if dtype == "unicode" else array.dtype == np.dtype(dtype))
        if not ok:
            raise error(f"{where}: array {name!r} must be {ndim}-D {dtype}, got "
                        f"{getattr(array, 'dtype', type(array).__name__)} with shape {getattr(array, 'shape', '?')}")
    return arrays


__all__ = ["InputError", "Checked", "spec", "coerce", "require", "bad_value", "is_number", "as_bool", "as_int",
           "as_float", "as_str", "check_arrays", "field_docs", "field_checks"]
