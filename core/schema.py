"""The one home of JSON checking: bounded parsing and declarative field specs.

Every JSON document the project reads (model descriptions, safetensors metadata, cache
manifests, run folders, sidecars) goes through `parse_json` (or `read_json_file`) and then
`check` against a spec built from the classes below. A failure raises the caller's error
class (`CheckpointError`, `CacheError`, ...) with one line naming the file, the field path
and what was expected::

    model.json: field 'generator.depth' must be an integer in 0..64, got 2147483648

Specs: `Int`, `Number` (always finite), `Str`, `Bool`, `Null`, `AnyJSON`, `List`, `Object`
(`Field` entries, required or not, unknown keys allowed or refused), `Map` (free keys, one
value spec) and `OneOf`. Checking returns the value unchanged.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

MAX_JSON_DEPTH = 64  # deeper nesting is refused before parsing (no document needs it)
MAX_JSON_BYTES = 64 << 20  # larger JSON files are refused before reading


class SchemaError(ValueError):
    """Default error of `check` and `parse_json` when the caller names none."""


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


_DEPTH_TOKENS = re.compile(r'\\.|["\[\]{}]', re.DOTALL)


def json_depth(text: str) -> int:
    """The deepest ``[``/``{`` nesting of ``text``, ignoring brackets inside strings (one
    pass over the quotes, escapes and brackets; an unterminated string ends the count)."""
    depth = best = 0
    in_string = False
    for m in _DEPTH_TOKENS.finditer(text):
        c = m.group()
        if in_string:
            if c == '"':
                in_string = False
        elif c == '"':
            in_string = True
        elif c in "[{":
            depth += 1
            best = max(best, depth)
        elif c in "]}":
            depth -= 1
    return best


def _refuse_constant(name: str):
    raise ValueError(f"non-finite number {name} is not allowed")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"number {text[:40]} does not fit a finite float")
    return value


def parse_json(
    text: str,
    where: str,
    error: type[Exception] = SchemaError,
    max_depth: int = MAX_JSON_DEPTH,
    allow_nan: bool = False,
) -> object:
    """``json.loads`` without surprises: nesting deeper than ``max_depth``, NaN / Infinity
    literals and numbers that overflow a float (unless ``allow_nan``: logs of a diverged
    run) and malformed text raise ``error`` naming ``where``."""
    if not isinstance(text, str):
        raise error(f"{where}: expected JSON text, got {type(text).__name__}")
    if json_depth(text) > max_depth:
        raise error(f"{where}: JSON nested deeper than {max_depth} levels")
    try:
        if allow_nan:
            return json.loads(text)
        return json.loads(text, parse_constant=_refuse_constant, parse_float=_finite_float)
    except (ValueError, RecursionError) as exc:
        raise error(f"{where}: not valid JSON ({exc})") from None


def read_json_file(
    path: str | os.PathLike,
    error: type[Exception] = SchemaError,
    max_bytes: int = MAX_JSON_BYTES,
    what: str = "JSON file",
    allow_nan: bool = False,
) -> object:
    """Read and `parse_json` a UTF-8 file of at most ``max_bytes``; errors name the file."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > max_bytes:
            raise error(f"{path}: {what} of {size} bytes, expected at most {max_bytes}")
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: cannot read the {what} ({exc})") from None
    return parse_json(text, str(path), error, allow_nan=allow_nan)


# --- specs ------------------------------------------------------------------------------


class Spec:
    """A JSON value's expected shape; `describe` is the phrase after "must be"."""

    def describe(self) -> str:  # pragma: no cover - every spec overrides it
        raise NotImplementedError

    def check(self, value, path: str, fail) -> None:
        raise NotImplementedError


@dataclass(frozen=True)
class Int(Spec):
    lo: int = 0
    hi: int = 2**31 - 1

    def describe(self) -> str:
        return f"an integer in {self.lo}..{self.hi}"

    def check(self, value, path, fail) -> None:
        if isinstance(value, bool) or not isinstance(value, int) or not self.lo <= value <= self.hi:
            fail(path, self, value)


@dataclass(frozen=True)
class Number(Spec):
    """A finite number (an integer is fine) in ``lo..hi``; ``open_lo`` excludes ``lo``."""

    lo: float = -math.inf
    hi: float = math.inf
    open_lo: bool = False
    finite: bool = True  # False: NaN and ±inf pass too (scores of a diverged run)

    def describe(self) -> str:
        if not self.finite:
            return "a number"
        left = "(" if self.open_lo else "["
        if self.lo == -math.inf and self.hi == math.inf:
            return "a finite number"
        if self.hi == math.inf:
            return f"a finite number {'>' if self.open_lo else '≥'} {self.lo:g}"
        return f"a number in {left}{self.lo:g}, {self.hi:g}]"

    def check(self, value, path, fail) -> None:
        if isinstance(value, bool) or not isinstance(value, int | float):
            fail(path, self, value)
        if not self.finite:
            return
        try:
            ok = math.isfinite(value) and self.lo <= value <= self.hi
        except OverflowError:  # an integer too large for a float
            ok = False
        if not ok or (self.open_lo and value == self.lo):
            fail(path, self, value)


@dataclass(frozen=True)
class Str(Spec):
    max_len: int = 4096
    choices: tuple[str, ...] = ()
    nonempty: bool = False

    def describe(self) -> str:
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        return (
            f"a {'non-empty ' if self.nonempty else ''}string of at most {self.max_len} characters"
        )

    def check(self, value, path, fail) -> None:
        if not isinstance(value, str) or len(value) > self.max_len:
            fail(path, self, value)
        if (self.choices and value not in self.choices) or (self.nonempty and not value):
            fail(path, self, value)


@dataclass(frozen=True)
class Bool(Spec):
    def describe(self) -> str:
        return "true or false"

    def check(self, value, path, fail) -> None:
        if not isinstance(value, bool):
            fail(path, self, value)


@dataclass(frozen=True)
class Null(Spec):
    def describe(self) -> str:
        return "null"

    def check(self, value, path, fail) -> None:
        if value is not None:
            fail(path, self, value)


@dataclass(frozen=True)
class AnyJSON(Spec):
    """Anything `parse_json` returns (its depth is already bounded)."""

    def describe(self) -> str:
        return "any JSON value"

    def check(self, value, path, fail) -> None:
        return None


@dataclass(frozen=True)
class OneOf(Spec):
    options: tuple[Spec, ...]

    def describe(self) -> str:
        return " or ".join(o.describe() for o in self.options)

    def check(self, value, path, fail) -> None:
        for option in self.options:
            try:
                option.check(value, path, _raise_mismatch)
            except (_Mismatch, _Unknown):
                continue
            return
        fail(path, self, value)


def optional(spec: Spec) -> Spec:
    """``spec`` or null."""
    return OneOf((spec, Null()))


@dataclass(frozen=True)
class List(Spec):
    item: Spec
    min_len: int = 0
    max_len: int = 100_000
    what: str = ""  # the description, when the default one is too long

    def describe(self) -> str:
        if self.what:
            return self.what
        size = (
            f"{self.min_len}..{self.max_len}"
            if self.min_len != self.max_len
            else f"exactly {self.min_len}"
        )
        return f"a list of {size} items, each {self.item.describe()}"

    def check(self, value, path, fail) -> None:
        if not isinstance(value, list) or not self.min_len <= len(value) <= self.max_len:
            fail(path, self, value)
        for i, item in enumerate(value):
            self.item.check(item, f"{path}[{i}]", fail)


@dataclass(frozen=True)
class Field:
    spec: Spec
    required: bool = True


@dataclass(frozen=True)
class Object(Spec):
    """A JSON object with known ``fields``; other keys are allowed (``extra=None``),
    checked against ``extra`` or refused (``closed=True``)."""

    fields: dict[str, Field] = field(default_factory=dict)
    extra: Spec | None = None
    closed: bool = False
    max_keys: int = 10_000

    def describe(self) -> str:
        return "an object"

    def check(self, value, path, fail) -> None:
        if not isinstance(value, dict) or len(value) > self.max_keys:
            fail(path, self, value)
        for key, f in self.fields.items():
            sub = f"{path}.{key}" if path else key
            if key not in value:
                if f.required:
                    fail(sub, f.spec, _MISSING)
                continue
            f.spec.check(value[key], sub, fail)
        for key, item in value.items():
            if key in self.fields:
                continue
            sub = f"{path}.{key}" if path else key
            if self.closed:
                raise _Unknown(sub)
            if self.extra is not None:
                self.extra.check(item, sub, fail)


@dataclass(frozen=True)
class Map(Spec):
    """An object with free keys (strings of at most ``key_len``), every value ``value``."""

    value: Spec
    max_keys: int = 10_000
    key_len: int = 4096

    def describe(self) -> str:
        return f"an object of at most {self.max_keys} entries"

    def check(self, value, path, fail) -> None:
        if not isinstance(value, dict) or len(value) > self.max_keys:
            fail(path, self, value)
        for key, item in value.items():
            if len(key) > self.key_len:
                fail(path, self, value)
            self.value.check(item, f"{path}.{key}" if path else key, fail)


class _MissingType:
    def __repr__(self) -> str:
        return "nothing (the field is missing)"


_MISSING = _MissingType()


class _Mismatch(Exception):
    pass


class _Unknown(Exception):
    pass


def _raise_mismatch(path, spec, value):
    raise _Mismatch


def check(value, spec: Spec, where: str, error: type[Exception] = SchemaError, path: str = ""):
    """``value`` if it matches ``spec``; else ``error``: "WHERE: field 'PATH' must be ...,
    got VALUE" (the top level: "WHERE: expected ..."). Returns ``value``."""

    def fail(at: str, spec: Spec, got) -> None:
        shown = repr(got) if got is _MISSING else _shown(got)
        if not at:
            raise error(f"{where}: expected {spec.describe()}, got {shown}")
        raise error(f"{where}: field {at!r} must be {spec.describe()}, got {shown}")

    try:
        spec.check(value, path, fail)
    except _Unknown as exc:
        raise error(f"{where}: unknown field {exc.args[0]!r}") from None
    return value
