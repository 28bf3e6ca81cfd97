"""The public API takes only what it documents, and says so in one line.

Each case below is a test (a truthy string for ``twitch`` is refused; OverflowError, ValueError
and TypeError become InputErrors; ``end='free'`` is accepted in any case); then hypothesis sweeps the API
with wrong types, NaN/inf, huge and negative values and wrong enums, and only an InputError, a
SimulationDiverged or a correct result may come out.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import musclepipe as mp
from musclepipe import End, InputError, ReflexPhase, RunSpec, SimulationDiverged
from musclepipe.model.parameters import resolve

SHORT = 0.002  # s: 21 samples, enough for a result and fast


def one_line(exc: BaseException) -> str:
    text = str(exc)
    assert "\n" not in text and text
    return text


def test_twitch_must_be_a_bool():
    with pytest.raises(InputError) as e:
        mp.simulate(1, 100, duration=SHORT, twitch="no")
    assert "twitch" in one_line(e.value)
    assert mp.simulate(1, 100, duration=SHORT, twitch=np.bool_(True)).attrs["musclepipe"]["stimulation"] == "single_twitch"


@pytest.mark.parametrize("kw, name", [({"load": 10**400}, "load"), ({"substeps": 1e30}, "substeps"),
                                      ({"overrides": "x"}, "overrides"), ({"overrides": [("load_mass", 1)]}, "overrides"),
                                      ({"duration": 10**400}, "duration"), ({"load": float("nan")}, "load"),
                                      ({"overrides": {"load_mass": 10**400}}, "load_mass")])
def test_raw_python_errors_become_input_errors(kw, name):
    kw.setdefault("duration", SHORT)
    with pytest.raises(InputError) as e:
        mp.simulate(2, 100, **kw)
    assert name in one_line(e.value)


def test_runspec_checks_its_fields():
    for args, name in [((100, 0, None), "overrides"), ((100, "heavy"), "load"), ((True,), "frequency"),
                       ((100, 10**400), "load"), ((100, 0, "x"), "overrides")]:
        with pytest.raises(InputError) as e:
            RunSpec(*args)
        assert name in one_line(e.value)


@pytest.mark.parametrize("end", ["free", "FREE", " Free ", End.FREE])
def test_end_accepts_its_names_in_any_case(end):
    assert mp.simulate(1, 100, duration=SHORT, end=end).attrs["musclepipe"]["end"] == "free"


@pytest.mark.parametrize("end", ["held-then-free", "held_then_free", "HELD-THEN-FREE"])
def test_end_accepts_dashes_and_underscores(end):
    assert mp.simulate(9, 100, duration=SHORT, end=end).attrs["musclepipe"]["end"] == "held_then_free"


def test_reflex_phase_by_name_and_bad_enums_list_the_choices():
    df = mp.simulate(7, 100, duration=SHORT, reflex_phase="Integrated")
    assert df.attrs["musclepipe"]["reflex_phase"] == "integrated"
    with pytest.raises(InputError, match=r"^end 'loose' is not one of fixed, free, held-then-free$"):
        mp.simulate(1, 100, duration=SHORT, end="loose")
    with pytest.raises(InputError, match=r"^reflex_phase 1 is not one of product, integrated$"):
        mp.simulate(7, 100, duration=SHORT, reflex_phase=1)


def test_batch_specs_must_be_runspecs():
    for specs in ("abc", [100], [RunSpec(100), {"frequency": 100}], 5):
        with pytest.raises(InputError, match="specs"):
            mp.simulate_batch(1, specs, duration=SHORT)


def test_resolve_refuses_a_non_mapping():
    with pytest.raises(InputError, match="overrides"):
        resolve("x")  # type: ignore[arg-type]
    assert resolve(None)["load_mass"] == 0.030


# --- the hypothesis sweep ---------------------------------------------------------------------

def _slow(v) -> bool:
    """A duration that is valid but long (0.05 s .. 1e5 s): slow, not hostile."""
    try:
        return 0.05 < float(v) < 1e5 and not isinstance(v, (bool, np.bool_))
    except (TypeError, ValueError, OverflowError):
        return False


hostile = st.one_of(
    st.none(), st.booleans(), st.text(max_size=6), st.integers(-10**3, 10**3), st.integers(10**300, 10**400),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0, -1, 1e-300, 1e300, "100", "1e3", "free"]),
    st.lists(st.integers(), max_size=2), st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
    st.sampled_from([np.nan, np.float64(20.0), np.int64(100), np.bool_(False), complex(1, 1), End.FREE,
                     ReflexPhase.INTEGRATED, b"1"]),
)
frequencies = st.one_of(st.sampled_from([20, 40, 60, 80, 100, 100.0]), hostile)
durations = st.one_of(st.sampled_from([None, 0.001, SHORT, 0.05]), st.floats(1e-6, 0.05),
                      hostile.filter(lambda v: not _slow(v)))
overrides = st.one_of(st.none(), hostile, st.dictionaries(
    st.sampled_from(["load_mass", "filter_taps", "muscle_mass", "pe_damping", "filter_period", "nope"]),
    st.one_of(st.floats(1e-6, 10.0), hostile), max_size=2))

FAST = settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def check_result(fn):
    """fn() returns a correct result, or raises InputError / SimulationDiverged in one line."""
    try:
        out = fn()
    except (InputError, SimulationDiverged) as exc:
        one_line(exc)
        return None
    return out


def check_frame(df):
    assert isinstance(df, pd.DataFrame) and len(df) >= 2
    assert np.isfinite(df["time_s"].to_numpy()).all()


VALID = {"model": st.integers(1, 9), "frequency": st.sampled_from([20, 40, 60, 80, 100, 100.0, "60"]),
         "load": st.floats(0, 1), "duration": st.floats(1e-3, 0.05),
         "overrides": st.sampled_from([None, {}, {"load_mass": 0.05}, {"filter_taps": "100"}]),
         "twitch": st.sampled_from([False, True, np.bool_(True)]),
         "end": st.sampled_from([None, "free", "FIXED", "held-then-free", End.FIXED]),
         "reflex_phase": st.sampled_from(["product", "INTEGRATED", ReflexPhase.INTEGRATED]),
         "substeps": st.sampled_from([None, 1, 2, "3"]),
         "columns": st.sampled_from([None, ["se_force_N"], ("time_s", "ce_length_mm"), []]),
         "relations": st.sampled_from([None, mp.THESIS_RELATIONS])}
HOSTILE = {**{name: hostile for name in VALID}, "duration": durations, "overrides": overrides,
           "columns": st.one_of(hostile, st.lists(st.sampled_from(["se_force_N", "nope", 5]), max_size=2)),
           "relations": st.one_of(hostile, st.sampled_from(["nope.toml", "/etc/hostname", "/tmp"]))}


@FAST
@given(data=st.data(), which=st.sets(st.sampled_from(sorted(VALID)), max_size=2))
def test_simulate_takes_only_what_it_documents(data, which):
    """Valid arguments with one or two replaced by hostile ones (none: a valid call)."""
    kw = {name: data.draw(HOSTILE[name] if name in which else VALID[name], label=name) for name in VALID}
    if kw["duration"] is None:
        kw["duration"] = SHORT  # the thesis's 1-2 s would make the sweep slow
    df = check_result(lambda: mp.simulate(**kw))
    if not which:
        assert df is not None  # a valid call gives a result (or diverges: not with these)
    if df is not None:
        check_frame(df)
        meta = df.attrs["musclepipe"]
        assert isinstance(kw["twitch"], (bool, np.bool_))  # anything else must have been refused
        assert meta["stimulation"] == ("single_twitch" if kw["twitch"] else "tetanus")
        assert math.isfinite(meta["load_N"]) and 0 < meta["duration_s"] <= 0.05


@FAST
@given(specs=st.one_of(hostile, st.lists(st.builds(lambda f, l, o: (f, l, o), frequencies, st.floats(0, 1) | hostile,
                                                     overrides), max_size=3)),
       duration=durations, substeps=st.one_of(st.none(), st.integers(1, 2), hostile))
def test_runspec_and_simulate_batch(specs, duration, substeps):
    def go():
        if isinstance(specs, list) and specs and all(isinstance(s, tuple) for s in specs):
            built = [RunSpec(*s) for s in specs]
        else:
            built = specs
        return mp.simulate_batch(1, built, duration=SHORT if duration is None else duration, substeps=substeps)

    results = check_result(go)
    if results is not None:
        assert len(results) == len(specs)
        for r in results:
            assert (r.frame is None) == (r.error is not None)
            if r.frame is not None:
                check_frame(r.frame)


@FAST
@given(overrides=overrides)
def test_resolve(overrides):
    values = check_result(lambda: resolve(overrides))
    if values is not None:
        assert all(isinstance(v, float) and math.isfinite(v) for v in values.values())


@settings(max_examples=40, deadline=None)
@given(df=st.one_of(hostile, st.just(pd.DataFrame()), st.just(pd.DataFrame({"time_s": [0.0, 1e-4]}))))
def test_points_of_anything_but_a_frame(df):
    for fn in (mp.saturation_point, mp.ending_point):
        value = check_result(lambda: fn(df))
        if value is not None:
            assert isinstance(value, float)
