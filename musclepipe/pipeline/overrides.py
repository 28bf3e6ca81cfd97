"""Command-line overrides in Hydra's grammar (the subset a sweep needs).

    key=value            set (or add) a key
    +key=value, ++key=value   the same (Hydra's "add" / "force add"; accepted for familiarity)
    ~key  /  ~key=value  delete a key (back to its default)

    value := element (',' element)*      several elements: a sweep axis (Hydra's choice sweep)
    element := number | true | false | null | 'quoted' | "quoted" | bare-word
             | [element, ...]            a list (also an axis here)
             | {key: element, ...}       a dict (e.g. loads={start:0,stop:10,step:0.5})
             | range(start, stop[, step])   Python-like: stop excluded, floats allowed
             | choice(a, b, ...)         an axis, same as a,b,...

Keys are dotted paths: ``models``, ``loads``, ``output.every``, ``set.se_stiffness``; a bare
parameter name (``se_stiffness``) means ``set.se_stiffness`` (see :mod:`.config`).  Anything
that does not parse raises :class:`OverrideError` naming the override and the position.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from musclepipe.pipeline.errors import OverrideError


@dataclass(frozen=True)
class Override:
    text: str  # as given
    op: str  # "set" or "delete"
    key: tuple[str, ...]
    value: object = None  # None for a delete without value


_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_\-]*(\.[A-Za-z0-9_][A-Za-z0-9_\-]*)*$")
_INT = re.compile(r"[+-]?\d+$")
_FLOAT = re.compile(r"[+-]?(\d+\.\d*|\.\d+|\d+)([eE][+-]?\d+)?$")
_SPECIAL_FLOATS = {"nan": math.nan, "inf": math.inf, "+inf": math.inf, "-inf": -math.inf}
_FUNCTIONS = ("range", "choice")


class _Parser:
    def __init__(self, override: str, text: str, offset: int):
        self.override, self.s, self.i, self.offset = override, text, 0, offset

    def fail(self, what: str):
        raise OverrideError(f"override {self.override!r}: {what} at position {self.offset + self.i + 1}")

    def ws(self):
        while self.i < len(self.s) and self.s[self.i].isspace():
            self.i += 1

    def peek(self) -> str:
        return self.s[self.i] if self.i < len(self.s) else ""

    def value(self):
        items = [self.element()]
        self.ws()
        while self.peek() == ",":
            self.i += 1
            items.append(self.element())
            self.ws()
        if self.i != len(self.s):
            self.fail(f"unexpected {self.peek()!r}")
        if len(items) == 1:
            return items[0]
        return _flatten_sweep(items)

    def element(self):
        self.ws()
        c = self.peek()
        if c == "":
            self.fail("missing value")
        if c in ",)]}:":
            self.fail(f"empty element before {c!r}")
        if c == "[":
            return self.sequence("[", "]")
        if c == "{":
            return self.mapping()
        if c in "'\"":
            return self.quoted(c)
        start = self.i
        word = self.bare()
        if self.peek() == "(":
            if word not in _FUNCTIONS:
                self.i = start
                self.fail(f"unsupported function {word!r} (range and choice are supported)")
            args, kwargs = self.call()
            return _call(self, word, args, kwargs)
        return _primitive(word)

    def bare(self) -> str:
        start = self.i
        while self.i < len(self.s) and self.s[self.i] not in ",()[]{}:'\"=" and not self.s[self.i].isspace():
            self.i += 1
        word = self.s[start:self.i]
        if not word:
            self.fail(f"unexpected {self.peek()!r}")
        return word

    def quoted(self, q: str) -> str:
        self.i += 1
        out = []
        while self.i < len(self.s) and self.s[self.i] != q:
            if self.s[self.i] == "\\" and self.i + 1 < len(self.s):
                self.i += 1
            out.append(self.s[self.i])
            self.i += 1
        if self.i >= len(self.s):
            self.fail(f"unterminated {q}quoted{q} string")
        self.i += 1
        return "".join(out)

    def sequence(self, open_: str, close: str) -> list:
        self.i += 1
        self.ws()
        items: list = []
        if self.peek() == close:
            self.i += 1
            return items
        while True:
            it = self.element()
            items.extend(it.values if isinstance(it, _Axis) else [it])
            self.ws()
            c = self.peek()
            if c == ",":
                self.i += 1
                continue
            if c == close:
                self.i += 1
                return items
            self.fail(f"expected ',' or {close!r}" if c else f"missing {close!r}")

    def mapping(self) -> dict:
        self.i += 1
        out: dict = {}
        self.ws()
        if self.peek() == "}":
            self.i += 1
            return out
        while True:
            self.ws()
            key = self.bare()
            self.ws()
            if self.peek() != ":":
                self.fail("expected ':' after a dict key")
            self.i += 1
            it = self.element()
            out[key] = it.values if isinstance(it, _Axis) else it
            self.ws()
            c = self.peek()
            if c == ",":
                self.i += 1
                continue
            if c == "}":
                self.i += 1
                return out
            self.fail("expected ',' or '}'" if c else "missing '}'")

    def call(self):
        self.i += 1  # (
        args, kwargs = [], {}
        self.ws()
        if self.peek() == ")":
            self.i += 1
            return args, kwargs
        while True:
            self.ws()
            m = re.match(r"([A-Za-z_]\w*)\s*=", self.s[self.i:])
            if m:
                self.i += m.end()
                kwargs[m.group(1)] = self.element()
            else:
                if kwargs:
                    self.fail("positional argument after a keyword argument")
                args.append(self.element())
            self.ws()
            c = self.peek()
            if c == ",":
                self.i += 1
                continue
            if c == ")":
                self.i += 1
                return args, kwargs
            self.fail("expected ',' or ')'" if c else "missing ')'")


def _flatten_sweep(items: list) -> list:
    """``a,b`` and ``range(...),c``: the elements of a sweep, ranges expanded in place."""
    out: list = []
    for it in items:
        if isinstance(it, _Axis):
            out.extend(it.values)
        else:
            out.append(it)
    return out


class _Axis:
    """The result of range()/choice(): a sweep axis, which becomes a list."""

    def __init__(self, values: list):
        self.values = values


def _primitive(word: str):
    low = word.lower()
    if low == "true":
        return True
    if low == "false":
        return False
    if low == "null":
        return None
    if _INT.match(word):
        return int(word)
    if _FLOAT.match(word):
        return float(word)
    if low in _SPECIAL_FLOATS:
        return _SPECIAL_FLOATS[low]
    return word


def frange(start: float, stop: float, step: float) -> list:
    """Python-range semantics for floats: start, start+step, ... while < stop (> for step < 0).

    Values are start + i*step rounded to 12 significant digits, so 0.1-steps give 0.3, not
    0.30000000000000004; a stop within 1e-9 steps of a grid point counts as reached (excluded).
    """
    n = math.ceil((stop - start) / step - 1e-9)
    vals = [_tidy(start + i * step) for i in range(max(0, n))]
    if all(isinstance(v, int) for v in (start, stop, step)):
        return [int(v) for v in vals]
    return vals


def _tidy(x: float) -> float:
    return float(f"{x:.12g}") + 0.0


def _call(p: _Parser, name: str, args: list, kwargs: dict):
    if name == "choice":
        if kwargs:
            p.fail("choice() takes no keyword arguments")
        if not args:
            p.fail("choice() needs at least one value")
        return _Axis(_flatten_sweep(args))
    # range(stop) / range(start, stop[, step]) and keywords start/stop/step
    names = ("start", "stop", "step")
    if len(args) == 1 and not kwargs:
        args = [0, args[0]]
    if len(args) > 3:
        p.fail("range() takes at most 3 arguments")
    vals = dict(zip(names, args))
    for k, v in kwargs.items():
        if k not in names:
            p.fail(f"range() has no argument {k!r}")
        if k in vals:
            p.fail(f"range() got {k!r} twice")
        vals[k] = v
    vals.setdefault("step", 1)
    for k in names:
        if k not in vals:
            p.fail(f"range() needs {k}")
        v = vals[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            p.fail(f"range() {k} {v!r} is not a finite number")
    if vals["step"] == 0:
        p.fail("range() step must not be 0")
    if (vals["stop"] - vals["start"]) / vals["step"] > 1_000_000:
        p.fail("range() has more than 1,000,000 values")
    return _Axis(frange(vals["start"], vals["stop"], vals["step"]))


def parse_override(text: str) -> Override:
    """One override string -> :class:`Override`; :class:`OverrideError` if it does not parse."""
    s = text.strip()
    op = "set"
    offset = len(text) - len(text.lstrip())
    if s.startswith("~"):
        op, s, offset = "delete", s[1:], offset + 1
    elif s.startswith("++"):
        s, offset = s[2:], offset + 2
    elif s.startswith("+"):
        s, offset = s[1:], offset + 1
    if "=" not in s:
        if op == "delete":
            key = s.strip()
            if not _KEY.match(key):
                raise OverrideError(f"override {text!r}: {key!r} is not a key (letters, digits, _ and .)")
            return Override(text, op, tuple(key.split(".")))
        raise OverrideError(f"override {text!r} is not KEY=VALUE (or ~KEY to delete)")
    key, raw = s.split("=", 1)
    key = key.strip()
    if not _KEY.match(key):
        raise OverrideError(f"override {text!r}: {key!r} is not a key (letters, digits, _ and .)")
    vstart = offset + s.index("=") + 1
    if op == "delete" and raw.strip() == "":
        return Override(text, op, tuple(key.split(".")))
    value = _Parser(text, raw, vstart).value()
    if isinstance(value, _Axis):
        value = value.values
    return Override(text, op, tuple(key.split(".")), value)


def parse_overrides(texts) -> list[Override]:
    return [parse_override(t) for t in texts]
