"""fv and fl as data (musclepipe.model.relations): files, validation, metadata, and a hidden fv
that the kernel, the numpy lookup and the independent reference solver all follow."""

import numpy as np
import pytest

import musclepipe as mp
from musclepipe.errors import InputError
from musclepipe.model.relations import THESIS_RELATIONS, Relations, load_relations
from musclepipe.numerics.reference import simulate_reference

#: A hidden 100 Hz fv: other nodes (11, unevenly spaced, not the thesis's 14) and factors
#: 6-30 % away from the thesis table where both have values.
HIDDEN_V = (-50.0, -30.0, -12.0, -4.0, 0.0, 3.0, 9.0, 17.0, 26.0, 36.0, 47.0)
HIDDEN_FV = (1.45, 1.42, 1.38, 1.22, 1.0, 0.72, 0.42, 0.24, 0.12, 0.05, 0.0)


def _hidden() -> Relations:
    return Relations({**THESIS_RELATIONS.fv, 100: (HIDDEN_V, HIDDEN_FV)}, THESIS_RELATIONS.fl, source="hidden")


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_the_hidden_fv_differs_from_the_thesis_table():
    v = np.linspace(-40.0, 40.0, 81)
    v = v[np.abs(v) > 2.0]  # fv(0) = 1 in both
    rel = np.abs(_hidden().fv_factor(100, v) - THESIS_RELATIONS.fv_factor(100, v)) / np.maximum(
        THESIS_RELATIONS.fv_factor(100, v), 0.05)
    assert np.median(rel) >= 0.05, np.median(rel)


def test_hidden_fv_kernel_follows_the_numpy_lookup_at_every_sample():
    df = mp.simulate(4, 100, 2.0, 1.0, relations=_hidden(), columns=["ce_velocity_filtered_cm_s", "fv_factor"])
    v = df.ce_velocity_filtered_cm_s.to_numpy()
    np.testing.assert_allclose(df.fv_factor.to_numpy(), _hidden().fv_factor(100, v), rtol=0, atol=1e-12)
    assert len(np.unique(np.searchsorted(HIDDEN_V, v))) >= 3  # crossed nodes: pairs picked again
    thesis = mp.simulate(4, 100, 2.0, 1.0, columns=["fv_factor"])
    assert np.max(np.abs(thesis.fv_factor.to_numpy() - df.fv_factor.to_numpy())) > 0.05


def test_hidden_fv_kernel_matches_the_reference_solver():
    kernel = mp.simulate(4, 100, 5.0, 0.3, relations=_hidden())
    ref = simulate_reference(4, 100, 5.0, 0.3, relations=_hidden())
    for col in ("ce_length_mm", "total_length_mm", "se_force_N"):
        a, b = kernel[col].to_numpy(), ref[col].to_numpy()
        assert np.max(np.abs(a - b)) <= 1e-3 * (b.max() - b.min()), col
    thesis = simulate_reference(4, 100, 5.0, 0.3)
    assert np.max(np.abs(thesis.ce_length_mm.to_numpy() - ref.ce_length_mm.to_numpy())) > 0.05  # it mattered


def test_thesis_relations_are_the_default_and_recorded():
    df = mp.simulate(4, 100, 1.0, 0.05)
    assert df.attrs["musclepipe"]["relations"] == "thesis"
    same = mp.simulate(4, 100, 1.0, 0.05, relations=Relations(dict(THESIS_RELATIONS.fv), dict(THESIS_RELATIONS.fl)))
    assert same.attrs["musclepipe"]["relations"] == "thesis"
    np.testing.assert_array_equal(df.to_numpy(), same.to_numpy())
    meta = mp.simulate(4, 100, 1.0, 0.05, relations=_hidden()).attrs["musclepipe"]["relations"]
    assert meta["digest"].startswith("sha256:") and meta["fv"]["100"]["velocity_cm_s"] == list(HIDDEN_V)


TOML = """
[fv.100]
velocity_cm_s = [-50, -30, -12, -4, 0, 3, 9, 17, 26, 36, 47]
factor = [1.45, 1.42, 1.38, 1.22, 1.0, 0.72, 0.42, 0.24, 0.12, 0.05, 0.0]

[fl.60]
ratio = [0.5, 0.8, 1.0, 1.2, 1.5]
factor = [0.0, 0.5, 0.6, 0.5, 0.0]
"""


def test_toml_and_csv_files_give_the_same_relations(tmp_path):
    from_toml = load_relations(_write(tmp_path, "r.toml", TOML))
    rows = ["relation,frequency_hz,x,factor"]
    rows += [f"fv,100,{x},{y}" for x, y in zip(HIDDEN_V, HIDDEN_FV)]
    rows += [f"fl,60,{x},{y}" for x, y in zip((0.5, 0.8, 1.0, 1.2, 1.5), (0.0, 0.5, 0.6, 0.5, 0.0))]
    from_csv = load_relations(_write(tmp_path, "r.csv", "\n".join(rows) + "\n"))
    assert dict(from_toml.fv) == dict(from_csv.fv) and dict(from_toml.fl) == dict(from_csv.fl)
    assert from_toml.fv[100] == (HIDDEN_V, HIDDEN_FV)
    assert from_toml.fv[60] == THESIS_RELATIONS.fv[60]  # not given: the thesis's
    assert from_toml.fl[100] == THESIS_RELATIONS.fl[100]
    assert from_toml.digest == from_csv.digest != "thesis"
    # a path works as relations= too, in the batch entry point as well
    df = mp.simulate_batch(3, [mp.RunSpec(60, 1.0)], 0.2, relations=str(tmp_path / "r.toml"))[0].frame
    np.testing.assert_allclose(df.fl_factor.to_numpy(), from_toml.fl_factor(60, df.ce_length_mm.to_numpy() / 40.0),
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("body, expected", [
    ("[fv.100]\nvelocity_cm_s = [-1, 1, 1]\nfactor = [1, 1, 0]\n", "fv at 100 Hz, node 2: velocity_cm_s 1"),
    ("[fv.100]\nvelocity_cm_s = [-1, 1]\nfactor = [1, nan]\n", "fv at 100 Hz, node 1: factor nan is not a finite"),
    ("[fv.100]\nvelocity_cm_s = [1, 2]\nfactor = [0.2, 1.0]\n", "fv at 100 Hz: fv(0) = -0.6"),
    ("[fv.100]\nvelocity_cm_s = [-1, 1]\nfactor = [-1, 0]\n", "fv at 100 Hz: fv(0) = -0.5 must be > 0"),
    ("[fl.60]\nratio = [1.0]\nfactor = [1.0]\n", "fl at 60 Hz: needs at least 2 nodes"),
    ("[fl.60]\nratio = [0.5, 1.0]\nfactor = [1.0]\n", "fl at 60 Hz: 2 ratio nodes but 1 factors"),
    ("[fl.60]\nratio = [0.5, 'a']\nfactor = [1.0, 1.0]\n", "fl at 60 Hz, node 1: ratio 'a'"),
    ("[fl.50]\nratio = [0.5, 1.0]\nfactor = [1.0, 1.0]\n", "50 Hz has no fv table"),
    ("[fx.60]\nratio = [0.5, 1.0]\n", "unknown table 'fx'"),
    ("[fl.60]\nx = [0.5, 1.0]\nfactor = [1.0, 1.0]\n", "needs exactly the keys ratio and factor"),
    ("[fl.sixty]\nratio = [0.5, 1.0]\nfactor = [1.0, 1.0]\n", "frequency 'sixty' is not a whole number"),
    ("[fl.60\n", "not valid TOML"),
])
def test_bad_toml_is_one_line_naming_file_frequency_and_node(tmp_path, body, expected):
    _assert_one_line_error(_write(tmp_path, "bad.toml", body), expected)


def _assert_one_line_error(path, expected):
    with pytest.raises(InputError) as e:
        load_relations(path)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg and expected in msg, msg


@pytest.mark.parametrize("rows, expected", [
    ("relation,frequency,x,factor\n", "the header must be relation,frequency_hz,x,factor"),
    ("relation,frequency_hz,x,factor\nfq,100,0,1\n", "line 2: relation 'fq' is not fv or fl"),
    ("relation,frequency_hz,x,factor\nfl,60,0.5,0\nfl,60,zero,1\n", "line 3: x 'zero' is not a number"),
    ("relation,frequency_hz,x,factor\nfl,60,0.5,0\nfl,60,0.4,1\n", "fl at 60 Hz, node 1: ratio 0.4"),
])
def test_bad_csv_is_one_line(tmp_path, rows, expected):
    _assert_one_line_error(_write(tmp_path, "bad.csv", rows), expected)


def test_bad_relations_arguments(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        mp.simulate(4, 100, relations=tmp_path / "missing.toml")
    with pytest.raises(InputError, match="expected a .toml or .csv"):
        load_relations(_write(tmp_path, "r.json", "{}"))
    with pytest.raises(InputError, match="is not a Relations"):
        mp.simulate(4, 100, relations=42)
    with pytest.raises(InputError, match="frequency 50 Hz is not one of 20, 40, 60, 80, 100"):
        mp.simulate(4, 50, relations=_hidden())


def test_a_new_frequency_with_both_tables_can_be_simulated(tmp_path):
    body = TOML.replace("[fv.100]", "[fv.50]").replace("[fl.60]", "[fl.50]")
    rel = load_relations(_write(tmp_path, "f50.toml", body))
    assert 50 in rel.frequencies
    df = mp.simulate(4, 50, 1.0, 0.2, relations=rel)
    assert df.stimulus_count.iloc[-1] == 11  # t = 0, 0.02, ..., 0.2
