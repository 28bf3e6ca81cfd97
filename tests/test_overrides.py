"""Overrides: Hydra's grammar through hydra-core's OverridesParser, and one meaning of range."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from musclepipe.pipeline import (
    ConfigError,
    OverrideError,
    config_from_dict,
    parse_override,
)


@pytest.mark.parametrize("text, key, value", [
    ("models=1,4", ("models",), [1, 4]),
    ("frequencies=range(20,101,20)", ("frequencies",), [20, 40, 60, 80, 100]),
    ("loads=range(0,1,0.25)", ("loads",), [0.0, 0.25, 0.5, 0.75]),
    ("loads=range(0, 0.35, 0.1)", ("loads",), [0.0, 0.1, 0.2, 0.3]),
    ("loads=range(3)", ("loads",), [0, 1, 2]),
    ("loads=range(start=1,stop=3)", ("loads",), [1, 2]),
    ("loads=range(1,0,-0.25)", ("loads",), [1.0, 0.75, 0.5, 0.25]),
    ("se_stiffness=1500,3000", ("se_stiffness",), [1500, 3000]),
    ("set.se_stiffness=2e3", ("set", "se_stiffness"), 2000.0),
    ("loads=[1, 2.5]", ("loads",), [1, 2.5]),
    ("loads={start:0,stop:1,step:0.5}", ("loads",), {"start": 0, "stop": 1, "step": 0.5}),
    ("loads=choice(1,2),range(5,7)", ("loads",), [1, 2, 5, 6]),
    ("loads=[range(0,3),7]", ("loads",), [0, 1, 2, 7]),
    ("loads=sort(3,1,2)", ("loads",), [1, 2, 3]),
    ("end=held-then-free", ("end",), "held-then-free"),
    ("twitch=true", ("twitch",), True),
    ("name='my-sweep'", ("name",), "my-sweep"),
    ("+output.every=10", ("output", "every"), 10),
    ("++output.precision=float32", ("output", "precision"), "float32"),
    ("  models=4 ", ("models",), 4),
    ("loads=nan", ("loads",), math.nan),
    ("loads=-1,-inf", ("loads",), [-1, -math.inf]),
])
def test_override_grammar(text, key, value):
    ov = parse_override(text)
    assert ov.op == "set" and ov.key == key and ov.text == text
    if isinstance(value, float) and math.isnan(value):
        assert math.isnan(ov.value)
    else:
        assert ov.value == value and type(ov.value) is type(value)
        if isinstance(value, list):
            assert [type(v) for v in ov.value] == [type(v) for v in value]


@pytest.mark.parametrize("text", ["~duration", "~duration=3"])
def test_override_delete(text):
    ov = parse_override(text)
    assert (ov.op, ov.key, ov.value) == ("delete", ("duration",), None)


@pytest.mark.parametrize("text, needle", [
    ("models", "is not KEY=VALUE"),
    ("models=", "missing value"),
    ("models=1,,4", "does not parse: extraneous input ','"),
    ("models=1,", "does not parse: unexpected end of input"),
    ("frequencies=range(20,)", "does not parse: no viable alternative at input 'range(20,)'"),
    ("frequencies=range(20", "does not parse: no viable alternative at input 'range(20'"),
    ("loads=interval(0,1)", "interval() is not supported"),
    ("loads=glob(*)", "glob() is not supported"),
    ("loads=shuffle(1,2)", "shuffle() is not supported"),
    ("loads=range(0,1,0)", "range().step must not be 0"),
    ("loads=range(5,1)", "is empty (the stop is excluded)"),
    ("loads=range(0,2e6)", "at most 1,000,000"),
    ("loads=range(a,b)", "mismatch type argument start"),
    ("=3", "is not a key"),
    ("models@pkg=3", "packages (KEY@PACKAGE) are not supported"),
    ("loads=[1,2", "no viable alternative at input '[1,2'"),
    ("name='abc", "an unclosed quote?"),
])
def test_override_errors_are_one_line_and_name_the_override(text, needle):
    with pytest.raises(OverrideError) as exc:
        parse_override(text)
    msg = str(exc.value)
    assert isinstance(exc.value, ConfigError)
    assert msg.startswith(f"override {text!r}") and needle in msg and "\n" not in msg, msg
    assert "https://" not in msg and "BRACKET_OPEN" not in msg


def _loads(raw, overrides=()):
    return config_from_dict({"sweep": {"models": 4, "frequencies": 100, "loads": raw}}, list(overrides)).grids[0].loads


@pytest.mark.parametrize("start, stop, step", [(0, 10, 0.5), (0, 1.0, 0.3), (0, 0.35, 0.1), (1, 19.9, 0.1),
                                               (0, 20, 2), (5, 0, -1.25)])
def test_range_means_the_same_in_a_config_and_in_an_override(start, stop, step):
    """The stop is excluded everywhere: a TOML range table, an override dict, Hydra's range()."""
    table = {"start": start, "stop": stop, "step": step}
    in_config = _loads(table)
    as_dict = _loads(0.0, [f"loads={{start:{start},stop:{stop},step:{step}}}"])
    as_range = _loads(0.0, [f"loads=range({start},{stop},{step})"])
    assert in_config == as_dict == as_range
    n = math.ceil((stop - start) / step - 1e-9)
    assert len(in_config) == n and stop not in in_config
    assert in_config[0] == start and math.isclose(in_config[-1], start + (n - 1) * step)


def test_hydra_is_imported_only_when_there_are_overrides():
    code = ("import sys; from musclepipe.pipeline import load_config; load_config('configs/example.toml'); "
            "print('hydra' in sys.modules); load_config('configs/example.toml', ['models=4']); "
            "print('hydra' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "True"]
