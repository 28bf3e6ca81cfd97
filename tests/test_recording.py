"""Rerun recordings: values read back equal the Parquet data, the blueprint, `rerun rrd verify`."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest
from rerun.chunk import (
    RrdReader,  # rerun-sdk is a dependency; its wheel brings the CLI: nothing is skipped
)

import musclepipe as mp
from musclepipe.analysis import recording
from musclepipe.analysis.recording import (
    RecordingError,
    read_back,
    view,
    viewer_command,
    write_recording,
)
from musclepipe.pipeline import (
    config_from_dict,
    expand,
    load_run,
    run_sweep,
    runs_index,
)

# CI=1 turns the rerun CLI's analytics off (no first-run banner, no config written, nothing sent)
RERUN_ENV = {**os.environ, "CI": "1"}

SWEEP = {"sweep": {
    "name": "rec", "duration": 0.3,
    "grid": [
        {"models": 4, "frequencies": 100, "loads": 5.0},
        {"models": 7, "frequencies": 40, "loads": 10.0},
        {"models": 1, "frequencies": 100, "twitch": True, "set": {"pe_damping": 500.0}},
    ],
}}
NAMES = {(4, 100): "m4_f100_ef5", (7, 40): "m7_f40_ef10", (1, 100): "m1_f100_ef0_twitch_pe_damping500"}
SCOPES = {  # entity -> DataFrame columns, in series order
    "forces": ["se_force_N", "se_left_force_N", "ce_force_N", "spindle_force_N"],
    "lengths": ["total_length_mm", "ce_length_mm", "spindle_se_length_mm"],
    "velocities": ["ce_velocity_cm_s", "ce_velocity_filtered_cm_s"],
    "spindle_velocity": ["spindle_se_velocity_filtered_mm_s"],
    "ia": ["ia_rate_hz", "stimulus_frequency_hz"],
    "factors": ["fv_factor", "fl_factor"],
}
SPINDLE_ONLY = {"spindle_force_N", "spindle_se_length_mm", "spindle_se_velocity_filtered_mm_s", "ia_rate_hz"}
REFLEX_ONLY = {"ia_rate_hz", "stimulus_frequency_hz"}  # the Ia panel: Models 7-8 only


def expected_columns(model: int, group: str) -> list[str]:
    m = mp.get_model(model)
    cols = [c for c in SCOPES[group] if (m.spindle or c not in SPINDLE_ONLY) and (m.reflex or c not in REFLEX_ONLY)]
    return [c for c in cols if (c != "fv_factor" or m.fv) and (c != "fl_factor" or m.fl)]


@pytest.fixture(scope="module")
def sweep_rrd(tmp_path_factory):
    """A real 3-run sweep into Parquet, read back with load_run, recorded into one .rrd."""
    tmp = tmp_path_factory.mktemp("rec")
    cfg = config_from_dict(SWEEP, path=None)
    summary = run_sweep(cfg, expand(cfg), tmp / "data", jobs=1)
    assert len(summary.failed) == 0 and len(summary.errors) == 0
    frames = [load_run(tmp / "data", rid) for rid in runs_index(tmp / "data").run_id]
    path = write_recording(iter(frames), tmp / "out" / "sweep.rrd")  # a generator, as the CLI passes it
    return path, frames


def blueprint_rows(path) -> dict:
    """Entity path -> {component: last value} of the file's blueprint store."""
    reader = RrdReader(path)
    (bp,) = reader.blueprints()
    rows: dict[str, dict] = {}
    for ch in reader.stream(store=bp).collect().stream():
        rb = ch.to_record_batch()
        for name in rb.schema.names:
            if ":" in name:
                rows.setdefault(ch.entity_path, {})[name] = rb.column(rb.schema.names.index(name)).to_pylist()[-1]
    return rows


def blueprint_of(path) -> dict:
    """From the file's blueprint store: views (name, queries), containers' names, time panel timeline."""
    rows = blueprint_rows(path)
    def one(value):  # mono components come back as one-element lists
        return value[0] if isinstance(value, list) and len(value) == 1 else value

    views = [(one(r["ViewBlueprint:display_name"]), rows.get(f"{e}/ViewContents", {}).get("ViewContents:query"))
             for e, r in rows.items() if "ViewBlueprint:display_name" in r]
    containers = [one(r.get("ContainerBlueprint:display_name")) for r in rows.values()
                  if "ContainerBlueprint:container_kind" in r]
    return {"views": views, "containers": containers, "timeline": one(rows["/time_panel"]["TimePanelBlueprint:timeline"])}


# ----------------------------------------------------------------------------- values


def test_values_read_back_equal_the_parquet_bit_for_bit(sweep_rrd):
    path, frames = sweep_rrd
    got = read_back(path, with_time=True)
    seen = set()
    for df in frames:
        meta = df.attrs["musclepipe"]
        base = f"/runs/{NAMES[meta['model'], meta['frequency_hz']]}"
        n = len(df)
        assert n == 3001
        for group in SCOPES:
            cols = expected_columns(meta["model"], group)
            entity = f"{base}/{group}"
            if not cols:
                assert entity not in got, entity
                continue
            t_ns, values = got[entity]
            seen.add(entity)
            assert values.dtype == np.float64 and values.shape == (n, len(cols)), entity
            assert np.array_equal(t_ns, np.arange(n, dtype=np.int64) * 100_000), entity  # 1e-4 s in ns
            assert np.array_equal(t_ns, np.rint(df.time_s.to_numpy() * 1e9).astype(np.int64))
            for j, c in enumerate(cols):
                ref = df[c].to_numpy()
                assert ref.dtype == np.float64
                assert values[:, j].tobytes() == ref.tobytes(), (entity, c)  # bit for bit
    assert seen == set(got)  # nothing else recorded
    # and the Parquet values are simulate()'s: the recording holds exactly the simulator's numbers
    ref = mp.simulate(7, 40, 10.0, 0.3)
    assert got["/runs/m7_f40_ef10/forces"][1][:, 3].tobytes() == ref.spindle_force_N.to_numpy().tobytes()


def test_what_each_model_has_and_how_it_is_named(sweep_rrd):
    path, _ = sweep_rrd
    got = read_back(path)
    assert got["/runs/m4_f100_ef5/forces"].shape[1] == 3  # no spindle force
    assert got["/runs/m7_f40_ef10/forces"].shape[1] == 4
    assert "/runs/m4_f100_ef5/spindle_velocity" not in got and "/runs/m7_f40_ef10/spindle_velocity" in got
    assert "/runs/m1_f100_ef0_twitch_pe_damping500/factors" not in got  # Model 1: neither fv nor fl
    assert not any(np.isnan(v).any() for v in got.values())
    names = {}
    for ch in RrdReader(path).stream().collect().stream():
        rb = ch.to_record_batch()
        if ch.is_static and "SeriesLines:names" in rb.schema.names:
            names[ch.entity_path] = rb.column(rb.schema.names.index("SeriesLines:names")).to_pylist()[0]
    assert names["/runs/m4_f100_ef5/forces"] == ["SE force", "left SE force", "CE force"]
    assert names["/runs/m7_f40_ef10/ia"] == ["Ia firing rate", "stimulus frequency"]
    assert "/runs/m4_f100_ef5/ia" not in names  # no reflex: no Ia panel
    assert set(names) == set(got)  # every series is styled, once


def test_the_blueprint_is_laid_out_like_the_thesis_scopes(sweep_rrd):
    path, _ = sweep_rrd
    bp = blueprint_of(path)
    assert bp["timeline"] == "sim_time"
    assert "Model 4: both relations (1 run)" in bp["containers"]
    assert "Model 7, 40 Hz, ef 10 N" in bp["containers"]  # a tab per run (3 runs <= MAX_RUN_TABS)
    m7 = {name: q for name, q in bp["views"] if q and all(p.startswith("/runs/m7_") for p in q)}
    assert set(m7) == {"Forces (N)", "Lengths (mm)", "CE velocity (cm/s)", "Spindle SE velocity (mm/s)",
                       "Ia (Hz)", "fv / fl factors"}
    assert m7["Forces (N)"] == ["/runs/m7_f40_ef10/forces"]
    m4 = {name for name, q in bp["views"] if q and all(p.startswith("/runs/m4_") for p in q)}
    assert "Spindle SE velocity (mm/s)" not in m4 and "Forces (N)" in m4

    # one run alone: one grid of its scopes, no tabs
    one = path.parent / "one.rrd"
    write_recording(mp.simulate(4, 100, 5.0, 0.05), one)
    bp1 = blueprint_of(one)
    assert bp1["containers"] == ["Model 4, 100 Hz, ef 5 N"]
    assert sorted(name for name, _ in bp1["views"]) == sorted(
        ["Forces (N)", "Lengths (mm)", "CE velocity (cm/s)", "fv / fl factors"])


def test_rerun_rrd_verify_passes(sweep_rrd):
    path, _ = sweep_rrd
    r = subprocess.run([*recording.rerun_cli(), "rrd", "verify", str(path)],
                       capture_output=True, text=True, env=RERUN_ENV, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "verified without error" in r.stderr and "Welcome to Rerun" not in r.stderr


# ----------------------------------------------------------------------------- options, files


def test_float32_and_decimated_frames_and_name_clashes(tmp_path, run):
    df = run(6, 60, 2.0, 0.2).copy()
    lean = df.iloc[::10].reset_index(drop=True)
    for c in lean.columns:
        if c != "time_s" and lean[c].dtype == np.float64:
            lean[c] = lean[c].astype(np.float32)  # as a precision = "float32" sweep stores them
    lean.attrs = {"musclepipe": dict(df.attrs["musclepipe"], run_id="abcdef0123456789")}
    path = write_recording([df, lean], tmp_path / "two.rrd", every=5, groups=("forces", "energy"))
    got = read_back(path, with_time=True)
    assert set(got) == {"/runs/m6_f60_ef2/forces", "/runs/m6_f60_ef2/energy",
                        "/runs/m6_f60_ef2_abcdef01/forces", "/runs/m6_f60_ef2_abcdef01/energy"}
    t, v = got["/runs/m6_f60_ef2/forces"]
    assert np.array_equal(t, np.arange(0, 2001, 5) * 100_000)
    assert v[:, 3].tobytes() == df.spindle_force_N.to_numpy()[::5].tobytes()
    t, v = got["/runs/m6_f60_ef2_abcdef01/energy"]
    assert len(t) == len(range(0, 201, 5))
    assert np.array_equal(v[:, 0], lean.work_ce_J.to_numpy()[::5].astype(np.float64))  # float32 widened exactly


def test_the_file_appears_whole_or_not_at_all(tmp_path, run):
    target = tmp_path / "r.rrd"
    target.write_bytes(b"old")

    def frames():
        yield run(4, 100, 5.0, 0.05)
        raise RuntimeError("reader died")

    with pytest.raises(RuntimeError):
        write_recording(frames(), target)
    assert target.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["r.rrd"]
    with pytest.raises(RecordingError, match="no runs"):
        write_recording([], target)
    with pytest.raises(RecordingError, match="unknown recording group 'scope'"):
        write_recording(run(4, 100, 5.0, 0.05), target, groups=("scope",))
    with pytest.raises(RecordingError, match="is a directory"):
        write_recording(run(4, 100, 5.0, 0.05), tmp_path)
    with pytest.raises(RecordingError, match=r"^cannot write '.*r\.rrd/x\.rrd'"):  # parent is a file
        write_recording(run(4, 100, 5.0, 0.05), target / "x.rrd")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.rrd"]
    write_recording(run(4, 100, 5.0, 0.05), target)
    assert target.read_bytes()[:4] == b"RRF2" and sorted(p.name for p in tmp_path.iterdir()) == ["r.rrd"]


def test_a_two_second_run_records_well_under_a_second(tmp_path, run):
    df = run(4, 100, 5.0)  # 2 s: 20,001 samples x 9 series (Model 4: no spindle, no reflex)
    write_recording(df, tmp_path / "warm.rrd")
    t0 = time.perf_counter()
    path = write_recording(df, tmp_path / "m4.rrd")
    elapsed = time.perf_counter() - t0
    assert elapsed < 0.5, elapsed  # measured ~0.02 s
    assert sum(v.size for v in read_back(path).values()) == 20001 * 9


# ----------------------------------------------------------------------------- viewer


def test_view_errors_in_one_line_and_starts_the_rerun_cli(tmp_path, run, monkeypatch):
    with pytest.raises(ValueError, match=r"^no recording at '.*missing\.rrd'$"):
        view(tmp_path / "missing.rrd")
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(RecordingError, match="not a Rerun recording"):
        view(tmp_path / "notes.txt")
    path = write_recording(run(4, 100, 5.0, 0.05), tmp_path / "r.rrd")

    started = []

    class FakeViewer:
        def __init__(self, cmd):
            started.append(cmd)

        def wait(self, timeout=None):
            return 0

        def poll(self):
            return 0

    monkeypatch.setattr(recording.viewer.subprocess, "Popen", FakeViewer)
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):
        monkeypatch.delenv(var, raising=False)
    if sys.platform.startswith("linux"):
        with pytest.raises(RecordingError, match="no display"):
            view(path)
        assert started == []
    assert view(path, web=True) == 0
    exe = recording.rerun_cli()
    assert len(exe) == 1 and os.path.basename(exe[0]).lower().startswith("rerun")  # the binary, not python
    assert started[-1] == [*exe, "--web-viewer", "--bind", "127.0.0.1", "--web-viewer-port", "9090", "--port", "9876",
                           str(path)]
    monkeypatch.setenv("DISPLAY", ":0")
    assert view(path) == 0
    assert started[-1] == viewer_command(path) == [*exe, str(path)]


def test_a_models_runs_are_overlaid_one_colour_per_run_with_a_legend_and_a_robust_axis(tmp_path, run):
    """Model 1's tab: a view per signal, every run a colour of its own named by the run (the
    legend), the CE-velocity axis not blown up by the b = 0 run; Ia only for Model 7; a release
    marker for Model 9."""
    m1 = [run(1, 100, 0.0, 0.3, o) for o in ((), (("pe_damping", 0.0),), (("muscle_mass", 0.2),),
                                             (("pe_rest_length", 0.03),), (("pe_damping", 500.0),),
                                             (("se_stiffness", 1000.0),))]
    frames = [*m1, run(7, 40, 10.0, 0.3), run(7, 100, 5.0, 0.3), run(9, 100, 1.0, 1.2), run(9, 100, 2.0, 1.2)]
    path = write_recording(frames, tmp_path / "m.rrd")
    rows = blueprint_rows(path)
    views = {e: r["ViewBlueprint:display_name"][0] for e, r in rows.items() if "ViewBlueprint:display_name" in r}
    overrides = [(e.split("/")[2], e.split("/overrides")[1].split("/visualizers")[0], r) for e, r in rows.items()
                 if "/ViewContents/overrides/" in e and "SeriesLines:colors" in r]
    se = [(ent, r) for v, ent, r in overrides if views[f"/view/{v}"] == "SE force (N)" and ent.startswith("/runs/m1_")]
    assert len(se) == len(m1)
    colours = {r["SeriesLines:colors"][r["SeriesLines:visible_series"].index(True)] for _, r in se}
    assert len(colours) == len(m1)  # a colour per run
    assert {r["SeriesLines:names"][0] for _, r in se} >= {"100 Hz, ef 0 N", "100 Hz, ef 0 N, pe_damping=0"}
    for _, r in se:  # only the SE force of each run's forces entity shows in this view
        assert r["SeriesLines:visible_series"] == [True, False, False]
    b0 = frames[1].ce_velocity_cm_s
    assert b0.abs().max() > 300  # the b = 0 run does blow up
    (vel,) = {v for v, ent, r in overrides if views[f"/view/{v}"] == "CE velocity (cm/s)" and ent.startswith("/runs/m1_")}
    lo, hi = rows[f"/view/{vel}/ScalarAxis"]["ScalarAxis:range"][0]
    others = [f.ce_velocity_cm_s for i, f in enumerate(m1) if i != 1]
    assert lo <= min(v.min() for v in others) and hi >= max(v.max() for v in others)  # every other run in view
    assert hi - lo < 0.25 * (b0.max() - b0.min())
    names = set(views.values())
    assert "Ia firing rate (Hz)" in names and "Ia (Hz)" in names  # Model 7's overlay and its own tab
    ia_views = [v for v, ent, r in overrides if views[f"/view/{v}"] == "Ia firing rate (Hz)"]
    assert ia_views and all(ent.startswith("/runs/m7_") for v, ent, r in overrides if v in ia_views)
    got = read_back(path, with_time=True)
    (t_ns, marker), = [v for k, v in got.items() if k.startswith("/runs/m9_f100_ef1") and k.endswith("/release")]
    m9 = frames[8]
    assert len(t_ns) == 1 and abs(t_ns[0] / 1e9 - 1.0) < 2e-3  # at the release (1 s)
    i = int(np.argmin(np.abs(m9.time_s.to_numpy() - t_ns[0] / 1e9)))
    assert marker[0, 0] == m9.total_length_mm.iloc[i]
