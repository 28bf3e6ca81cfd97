"""Command-line overrides, parsed by hydra-core's ``OverridesParser`` (Hydra's own grammar).

    key=value              set a key                 models=4   end=held-then-free
    +key=value, ++key=value  the same (Hydra's add / force-add, accepted for familiarity)
    ~key                   delete a key (back to its default)
    key=a,b,c              a sweep axis (Hydra's choice sweep); also choice(a,b), [a,b], sort(..)
    key=range(start, stop[, step])   a range, **stop excluded** (Python's and Hydra's meaning)
    key={start:0,stop:5,step:0.5}    a range table, read exactly as the same table in a config

``range`` means the same here and in a config file: :mod:`.axes` expands both, stop excluded
for ``step``, both ends included for ``num``.  Keys are dotted paths (``models``, ``output.every``,
``set.se_stiffness``); a bare parameter name (``se_stiffness``) means ``set.se_stiffness``.
Anything that does not parse or cannot apply is a one-line :class:`OverrideError` naming the
override.

Why hydra-core rather than TOML inline values: the README has always promised Hydra's grammar
(``models=1,4``, ``range(20,101,20)``, bare strings like ``end=held-then-free``, ``~duration``,
``+output.every=10``), and its users and scripts (``benchmarks/bench_sweep.py``) keep working
unchanged; TOML would need quotes around every string and has no ``range``.  The cost is a
pure-Python dependency (hydra-core, omegaconf, antlr4 runtime, PyYAML; ~2 MB) and its import,
paid only by a sweep that has overrides: it is imported inside :func:`parse_overrides`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from musclepipe.model.parameters import BY_NAME
from musclepipe.pipeline.axes import AXES, OUTPUT_KEYS, SELECT_KEYS, arange, suggest
from musclepipe.pipeline.errors import ConfigError, OverrideError

_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_\-]*(\.[A-Za-z0-9_][A-Za-z0-9_\-]*)*$")


@dataclass(frozen=True)
class Override:
    text: str  # as given
    op: str  # "set" or "delete"
    key: tuple[str, ...]
    value: object = None  # None for a delete


def _one_line(text: str, exc: Exception) -> OverrideError:
    """Hydra's message (several lines: a header, the ANTLR error, a link) as one line."""
    lines = [ln.strip() for ln in str(exc).splitlines()]
    lines = [ln for ln in lines if ln and not ln.startswith(("See https://", "Error parsing override"))
             and set(ln) != {"^"}]
    msg = "; ".join(lines) or type(exc).__name__
    msg = re.sub(r"\s*expecting (\{[^}]*\}|\S+)", "", msg)  # ANTLR's list of token names
    msg = msg.replace("mismatched input '<EOF>'", "unexpected end of input").replace("'<EOF>'", "end of input")
    msg = msg.replace(f"LexerNoViableAltException: {text}", "unreadable character (an unclosed quote?)")
    return OverrideError(f"override {text!r} does not parse: {msg}")


#: Deepest nesting of brackets (``[``, ``(``, ``{``, so ``choice(choice(..))`` too) and most
#: key parts an override may have: the deepest meaningful one, ``loads=choice(range(0,5,1))``,
#: is 2 deep.  Checked on the text before Hydra's recursive parser sees it (900 levels would be
#: a RecursionError traceback).
MAX_NESTING = 32
MAX_KEY_PARTS = 8


def _shown(text: str, limit: int = 60) -> str:
    """An override as quoted in a message: at most ``limit`` characters of it."""
    return repr(text) if len(text) <= limit else repr(text[:limit]) + f"... ({len(text):,} characters)"


def nesting(text: str) -> int:
    """The deepest bracket nesting of ``text`` outside quoted strings (Hydra's quotes, with
    backslash escapes)."""
    depth = deepest = 0
    quote = None
    escaped = False
    for ch in text:
        if quote is not None:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch in "([{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in ")]}":
            depth -= 1
    return deepest


def _check_size(text: str) -> None:
    key = text.split("=", 1)[0]
    if key.count(".") + 1 > MAX_KEY_PARTS:
        raise OverrideError(f"override {_shown(text)}: the key has {key.count('.') + 1:,} dotted parts "
                            f"(at most {MAX_KEY_PARTS})")
    if nesting(text) > MAX_NESTING:
        raise OverrideError(f"override {_shown(text)}: nested {nesting(text):,} deep (at most {MAX_NESTING} "
                            "levels of brackets or choice()/range())")


def _plain(text: str, v, top: bool = False):
    """A value from Hydra -> plain Python: a sweep becomes a list (ranges expanded here)."""
    from hydra.core.override_parser.types import ChoiceSweep, Glob, RangeSweep, Sweep

    if isinstance(v, ChoiceSweep):
        if v.shuffle:
            raise OverrideError(f"override {text!r}: shuffle() is not supported (a sweep's runs come in a fixed order)")
        return [x for item in v.list for x in _flat(text, item)]
    if isinstance(v, RangeSweep):
        if v.shuffle:
            raise OverrideError(f"override {text!r}: shuffle() is not supported (a sweep's runs come in a fixed order)")
        try:
            return arange("range()", v.start, v.stop, v.step)
        except ConfigError as exc:
            raise OverrideError(f"override {text!r}: {exc}") from None
    if isinstance(v, (Sweep, Glob)):  # interval(), glob(): not a finite list of values
        name = type(v).__name__.removesuffix("Sweep").lower()
        raise OverrideError(f"override {text!r}: {name}() is not supported (use a,b,..., choice() or range())")
    if isinstance(v, list):
        return [x for item in v for x in _flat(text, item)]
    if isinstance(v, dict):
        return {k: _plain(text, x) for k, x in v.items()}
    if isinstance(v, str) and v == "" and top:
        raise OverrideError(f"override {text!r}: missing value")
    return v


def _flat(text: str, item) -> list:
    """The elements an item contributes to a list or sweep: a nested sweep its values."""
    from hydra.core.override_parser.types import Sweep

    return _plain(text, item) if isinstance(item, Sweep) else [_plain(text, item)]


def parse_override(text: str) -> Override:
    """One override string -> :class:`Override`; :class:`OverrideError` if it does not parse."""
    return parse_overrides([text])[0]


def parse_overrides(texts) -> list[Override]:
    texts = list(texts)
    if not texts:
        return []
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    parser = OverridesParser.create()
    out = []
    for text in texts:
        s = text.strip()
        if "=" not in s and not s.startswith("~"):
            raise OverrideError(f"override {_shown(text)} is not KEY=VALUE (or ~KEY to delete)")
        _check_size(s)
        try:
            (ov,) = parser.parse_overrides([s])
            value = ov.value()
        except HydraException as exc:
            raise _one_line(text, exc) from None
        except RecursionError:  # not reached within MAX_NESTING; kept as the boundary's guard
            raise OverrideError(f"override {_shown(text)}: nested too deeply") from None
        key = ov.key_or_group
        if ov.package is not None:
            raise OverrideError(f"override {text!r}: packages (KEY@PACKAGE) are not supported")
        if not _KEY.match(key):
            raise OverrideError(f"override {text!r}: {key!r} is not a key (letters, digits, _ and .)")
        if ov.is_delete():  # ~key or ~key=value: either way back to the default
            out.append(Override(text, "delete", tuple(key.split("."))))
        else:
            out.append(Override(text, "set", tuple(key.split(".")), _plain(text, value, top=True)))
    return out


# ----------------------------------------------------------------------------- applying


def _target(ov: Override) -> tuple[str, str]:
    """(section, key): section is 'field', 'set' or 'output'."""
    key = list(ov.key)
    if key and key[0] == "sweep":
        key = key[1:]
    dotted = ".".join(key)
    if len(key) == 1 and key[0] in AXES + ("name", "description"):
        return "field", key[0]
    if len(key) == 1 and key[0] in BY_NAME:  # release_time is a parameter too
        return "set", key[0]
    if len(key) == 2 and key[0] == "set":
        if key[1] not in BY_NAME:
            raise OverrideError(f"override {ov.text!r}: unknown parameter {key[1]!r}{suggest(key[1], BY_NAME)}")
        return "set", key[1]
    if len(key) == 2 and key[0] == "output":
        if key[1] not in OUTPUT_KEYS:
            raise OverrideError(f"override {ov.text!r}: unknown key {dotted!r}{suggest(key[1], OUTPUT_KEYS)}")
        return "output", key[1]
    if key and key[0] == "grid":
        raise OverrideError(f"override {ov.text!r}: grid entries cannot be addressed; an override of KEY "
                            "applies to [sweep] and to every [[sweep.grid]] that sets KEY")
    choices = list(AXES) + ["name", "release_time"] + list(BY_NAME)
    raise OverrideError(f"override {ov.text!r}: unknown key {dotted!r}{suggest(dotted, choices)}")


def apply_override(sweep: dict, ov: Override, selections: dict) -> None:
    """Apply one override to the raw [sweep] table.  An override replaces KEY in [sweep] and in
    every [[sweep.grid]] that sets KEY, except models and frequencies: in a grid that sets them
    the override selects among the grid's own values (``selections``), so that
    ``thesis.toml models=9`` means the thesis's Model-9 runs."""
    section, key = _target(ov)
    grids = sweep.get("grid", [])
    grids = grids if isinstance(grids, list) else []
    if section == "output":
        out = sweep.setdefault("output", {})
        if not isinstance(out, dict):
            raise ConfigError("sweep.output must be a table")
        if ov.op == "delete":
            out.pop(key, None)
        else:
            out[key] = ov.value
        return
    if section == "set":
        tables = [sweep] + [g for g in grids if isinstance(g, dict)]
        for i, t in enumerate(tables):
            alias = t.pop("release_time", None) if key == "release_time" else None
            st = t.get("set")
            if st is None and (i == 0 or alias is not None):
                st = t.setdefault("set", {})
            if not isinstance(st, dict):
                continue
            if ov.op == "delete":
                st.pop(key, None)
            elif i == 0 or key in st or alias is not None:
                st[key] = ov.value
        return
    if key in SELECT_KEYS:
        if ov.op == "delete":
            selections.pop(key, None)
            targets = [sweep] + [g for g in grids if isinstance(g, dict) and key in g]
        else:
            selections[key] = ov.value
            targets = [sweep]
    else:
        targets = [sweep] + [g for g in grids if isinstance(g, dict) and key in g]
    for t in targets:
        if ov.op == "delete":
            t.pop(key, None)
        else:
            t[key] = ov.value
