"""The worked example of docs/extending.md, exactly as that page shows it: a tenth model (Model 6
with the hard stop of Model 8, without the reflex) defined in a few lines, simulated, its
energy balance checked."""

import dataclasses

import numpy as np

import musclepipe as mp
from musclepipe.model.catalogue import get_model


def test_a_tenth_model_in_a_few_lines():
    # --- docs/extending.md: begin
    m10 = dataclasses.replace(get_model(6), number=10, name="spindle, free, hard stop", hard_stop=True)
    df = mp.simulate(m10, 100, load=2.0, duration=0.5)
    work = df.work_ce_J + df.work_load_J
    residual = work - df.stored_energy_change_J - df.dissipated_J
    assert abs(residual).max() < 1e-4 * (abs(df.work_ce_J).max() + abs(df.work_load_J).max())
    # --- docs/extending.md: end
    assert df.attrs["musclepipe"]["model"] == 10
    # the hard stop acts (the spindle SE stays at or above its stop length, and touches it) and
    # Model 10 is neither Model 6 nor Model 8
    stop_mm = df.attrs["musclepipe"]["parameters"]["spindle_se_stop_length"] * 1e3
    assert df.spindle_se_length_mm.min() >= stop_mm - 1e-12
    assert np.isclose(df.spindle_se_length_mm.min(), stop_mm)
    m6 = mp.simulate(6, 100, load=2.0, duration=0.5)
    assert m6.spindle_se_length_mm.min() < stop_mm - 1e-3
    assert np.abs(df.total_length_mm - m6.total_length_mm).max() > 0.1
    # where Model 8's reflex fires (40 Hz, 10 N), Model 10 has none
    m8 = mp.simulate(8, 40, load=10.0, duration=0.5)
    m10 = mp.simulate(m10, 40, load=10.0, duration=0.5)
    assert m8.ia_rate_hz.max() > 10.0 and (m10.ia_rate_hz == 0.0).all()
    assert np.abs(m10.total_length_mm - m8.total_length_mm).max() > 0.1


def test_the_page_shows_the_code_the_test_runs():
    import inspect
    from pathlib import Path

    src = inspect.getsource(test_a_tenth_model_in_a_few_lines)
    body = src.split("# --- docs/extending.md: begin\n")[1].split("    # --- docs/extending.md: end")[0]
    code = "\n".join(line[4:] for line in body.splitlines())
    page = (Path(__file__).parents[1] / "docs" / "extending.md").read_text()
    assert code.strip() in page


def test_the_activation_part_as_the_page_uses_it():
    import math

    # --- docs/extending.md part: begin
    df = mp.simulate(1, 100, duration=0.1, excitation=1.0)
    p = df.attrs["musclepipe"]["parameters"]
    k = round(p["activation_time_constant"] / p["filter_period"])
    assert abs(df.activation[k] - (1.0 - math.exp(-1.0))) < 1e-9
    ramp = {"times": [0.0, 0.05, 0.15, 0.2], "levels": [0.0, 1.0, 1.0, 0.2]}
    df = mp.simulate(4, 100, load=2.0, duration=0.3, excitation=ramp)
    residual = df.work_ce_J + df.work_load_J - df.stored_energy_change_J - df.dissipated_J
    assert abs(residual).max() < 1e-5 * abs(df.work_ce_J).max()
    # --- docs/extending.md part: end
    assert df.activation.max() > 0.9 and df.work_ce_J.iloc[-1] > 1e-3


def _page():
    from pathlib import Path

    return (Path(__file__).parents[1] / "docs" / "extending.md").read_text()


def test_the_page_shows_the_part_code_the_test_runs():
    import inspect

    src = inspect.getsource(test_the_activation_part_as_the_page_uses_it)
    body = src.split("# --- docs/extending.md part: begin\n")[1].split("    # --- docs/extending.md part: end")[0]
    assert "\n".join(line[4:] for line in body.splitlines()).strip() in _page()


def test_the_page_shows_the_package_code_of_the_part():
    """The lines the page shows as the part's are the package's own (declaration, function, rhs)."""
    import inspect
    import re

    from musclepipe.numerics import kernel, layout, parts

    blocks = re.findall(r"```python\n(.*?)```", _page(), flags=re.S)
    declaration = next(b for b in blocks if "StateVar(" in b)
    assert declaration.strip() in inspect.getsource(layout)
    assert [v for v in layout.STATES if v.name == "act"] == [layout.StateVar("act", "activation")]
    function = next(b for b in blocks if b.startswith("def activation_rate"))
    code = inspect.getsource(parts.activation_rate.py_func)
    code = re.sub(r'\n    """.*?"""\n', "\n", code, flags=re.S).split("\n", 1)[1]  # no decorator, no docstring
    assert function.strip() == code.strip()
    rhs = next(b for b in blocks if "fce = c.fmax" in b)
    for line in rhs.strip().splitlines():
        assert line.strip() in inspect.getsource(kernel._rhs.py_func), line
