"""Relations as data from the user's surfaces: `musclepipe run --relations FILE` and a sweep
config's `relations = "FILE"` (run ids, files and bits follow the tables)."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
from typer.testing import CliRunner

import musclepipe as mp
from musclepipe.cli.main import app
from musclepipe.pipeline import config_from_dict, expand, load_config, load_run, run_sweep

HIDDEN = """[fv.100]
velocity_cm_s = [-50, -30, -12, -4, 0, 3, 9, 17, 26, 36, 47]
factor = [1.45, 1.42, 1.38, 1.22, 1.0, 0.72, 0.42, 0.24, 0.12, 0.05, 0.0]
"""


def _sweep(relations: str | None) -> dict:
    sweep = {"name": "rel", "models": [4], "frequencies": [100], "loads": [2.0], "duration": 0.3}
    if relations is not None:
        sweep["relations"] = relations
    return {"sweep": sweep}


def test_run_with_relations_writes_the_runs_of_those_tables(tmp_path):
    rel = tmp_path / "hidden.toml"
    rel.write_text(HIDDEN)
    out = tmp_path / "m4.parquet"
    res = CliRunner().invoke(app, ["run", "-m", "4", "-f", "100", "-l", "2", "--duration", "0.3", "--relations",
                                   str(rel), "--out", str(out)])
    assert res.exit_code == 0, res.output
    got = pq.read_table(out).column("se_force_N").to_numpy()
    want = mp.simulate(4, 100, 2.0, 0.3, relations=mp.load_relations(rel)).se_force_N.to_numpy()
    thesis = mp.simulate(4, 100, 2.0, 0.3).se_force_N.to_numpy()
    assert np.array_equal(got, want) and not np.allclose(got, thesis, rtol=1e-3)


def test_run_with_a_bad_relations_file_is_one_line(tmp_path):
    rel = tmp_path / "bad.toml"
    rel.write_text("[fv.100]\nvelocity_cm_s = [0, -1]\nfactor = [1, 1]\n")
    res = CliRunner().invoke(app, ["run", "-m", "4", "-f", "100", "--relations", str(rel), "--out",
                                   str(tmp_path / "x.parquet")])
    assert res.exit_code == 2 and res.output.startswith("error: ") and len(res.output.strip().splitlines()) == 1
    assert "bad.toml" in res.output and not (tmp_path / "x.parquet").exists()


def test_sweep_relations_change_the_run_id_and_the_bits(tmp_path):
    (tmp_path / "hidden.toml").write_text(HIDDEN)
    cfg_path = tmp_path / "rel.toml"
    cfg_path.write_text('[sweep]\nname = "rel"\nmodels = [4]\nfrequencies = [100]\nloads = [2.0]\nduration = 0.3\n'
                        'relations = "hidden.toml"\n')  # relative to the config's folder
    hidden, = expand(load_config(cfg_path))
    thesis, = expand(config_from_dict(_sweep(None)))
    assert hidden.run_id != thesis.run_id and hidden.config["relations"].startswith("sha256:")
    assert "relations" not in thesis.config  # the thesis's run ids are those of before
    cfg = load_config(cfg_path)
    summary = run_sweep(cfg, [hidden], str(tmp_path / "data"), jobs=1)
    assert summary.computed == 1 and not summary.failed
    frame = load_run(tmp_path / "data", hidden.run_id)
    want = mp.simulate(4, 100, 2.0, 0.3, relations=mp.load_relations(tmp_path / "hidden.toml"))
    assert np.array_equal(frame.se_force_N.to_numpy(), want.se_force_N.to_numpy())


def test_sweep_relations_errors_are_one_line(tmp_path):
    import pytest

    from musclepipe.pipeline import ConfigError

    with pytest.raises(ConfigError, match="sweep.relations") as exc:
        config_from_dict(_sweep(str(tmp_path / "missing.toml")))
    assert "\n" not in str(exc.value)
    with pytest.raises(ConfigError, match="sweep.relations must be the path"):
        config_from_dict(_sweep(3))  # type: ignore[arg-type]


def test_each_frame_of_a_batch_has_its_own_attrs(tmp_path):
    """The per-call part of the attrs is built once per call; a user's relations tables are
    still each frame's own (changing one frame's attrs leaves the others alone)."""
    rel = tmp_path / "hidden.toml"
    rel.write_text(HIDDEN)
    a, b = (r.frame for r in mp.simulate_batch(4, [mp.RunSpec(100, 1.0), mp.RunSpec(100, 2.0)], 0.05,
                                               relations=rel, columns=["se_force_N"]))
    assert a.attrs["musclepipe"]["relations"] == b.attrs["musclepipe"]["relations"]
    a.attrs["musclepipe"]["relations"]["fv"]["100"]["factor"][0] = -1.0
    a.attrs["musclepipe"]["model_name"] = "changed"
    assert b.attrs["musclepipe"]["relations"]["fv"]["100"]["factor"][0] == 1.45
    assert b.attrs["musclepipe"]["model_name"] != "changed"
    assert (a.attrs["musclepipe"]["load_N"], b.attrs["musclepipe"]["load_N"]) == (1.0, 2.0)
