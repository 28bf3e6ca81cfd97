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


def styles(path) -> dict[str, dict]:
    """Entity path -> its static series style {"names": [...], "colors": [...]}."""
    out: dict[str, dict] = {}
    for ch in RrdReader(path).stream().collect().stream():
        rb = ch.to_record_batch()
        if ch.is_static and "SeriesLines:names" in rb.schema.names:
            out[ch.entity_path] = {k: rb.column(rb.schema.names.index(f"SeriesLines:{k}")).to_pylist()[0]
                                   for k in ("names", "colors")}
    return out


def test_values_read_back_equal_the_parquet_bit_for_bit(sweep_rrd):
    """Several runs: an entity per signal (/runs/<run>/<scope>/<column>); one run: an entity per
    scope holding its signals as series.  Both bit for bit, on the 1e-4 s time grid."""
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
            assert not any(k.startswith(f"{base}/{group}/") for k in got if k.split("/")[-1] not in cols)
            for c in cols:
                entity = f"{base}/{group}/{c}"
                t_ns, values = got[entity]
                seen.add(entity)
                assert values.dtype == np.float64 and values.shape == (n, 1), entity
                assert np.array_equal(t_ns, np.arange(n, dtype=np.int64) * 100_000), entity  # 1e-4 s in ns
                assert np.array_equal(t_ns, np.rint(df.time_s.to_numpy() * 1e9).astype(np.int64))
                ref = df[c].to_numpy()
                assert ref.dtype == np.float64
                assert values[:, 0].tobytes() == ref.tobytes(), (entity, c)  # bit for bit
    assert seen == set(got)  # nothing else recorded
    # and the Parquet values are simulate()'s: the recording holds exactly the simulator's numbers
    ref = mp.simulate(7, 40, 10.0, 0.3)
    assert got["/runs/m7_f40_ef10/forces/spindle_force_N"][1][:, 0].tobytes() == ref.spindle_force_N.to_numpy().tobytes()
    one = write_recording(ref, path.parent / "m7.rrd")  # one run: its scopes
    forces = read_back(one)["/runs/m7_f40_ef10/forces"]
    assert forces.shape == (len(ref), 4)
    for j, c in enumerate(SCOPES["forces"]):
        assert forces[:, j].tobytes() == ref[c].to_numpy().tobytes(), c


def test_what_each_model_has_and_how_it_is_named(sweep_rrd):
    path, _ = sweep_rrd
    got = read_back(path)
    assert "/runs/m4_f100_ef5/forces/spindle_force_N" not in got  # Model 4 has no spindle
    assert "/runs/m7_f40_ef10/forces/spindle_force_N" in got
    assert not any(k.startswith("/runs/m4_f100_ef5/spindle_velocity") for k in got)
    assert "/runs/m7_f40_ef10/spindle_velocity/spindle_se_velocity_filtered_mm_s" in got
    assert not any(k.startswith("/runs/m1_f100_ef0_twitch_pe_damping500/factors") for k in got)  # neither fv nor fl
    assert not any(k.startswith("/runs/m4_f100_ef5/ia") for k in got)  # no reflex: no Ia
    assert "/runs/m7_f40_ef10/ia/ia_rate_hz" in got
    assert not any(np.isnan(v).any() for v in got.values())
    st = styles(path)
    assert set(st) == set(got)  # every series is styled, once
    # several runs: each signal named by its run (the legend of its model's overlays)
    assert st["/runs/m4_f100_ef5/forces/se_force_N"]["names"] == ["100 Hz, ef 5 N"]
    assert st["/runs/m1_f100_ef0_twitch_pe_damping500/lengths/ce_length_mm"]["names"] == [
        "100 Hz, ef 0 N, twitch, pe_damping=500"]
    # one run: a scope's series named by signal, in the signals' colours
    one = write_recording(mp.simulate(7, 40, 10.0, 0.05), path.parent / "one7.rrd")
    st1 = styles(one)
    assert st1["/runs/m7_f40_ef10/forces"]["names"] == ["SE force", "left SE force", "CE force", "spindle force"]
    assert st1["/runs/m7_f40_ef10/ia"]["names"] == ["Ia firing rate", "stimulus frequency"]
    assert len(set(st1["/runs/m7_f40_ef10/forces"]["colors"])) == 4


def test_the_blueprint_is_laid_out_like_the_thesis_scopes(sweep_rrd):
    path, _ = sweep_rrd
    bp = blueprint_of(path)
    assert bp["timeline"] == "sim_time"
    tabs = [c for c in bp["containers"] if c and c.startswith("Model ")]
    assert sorted(tabs) == ["Model 1: isometric contraction (1 run)", "Model 4: both relations (1 run)",
                            "Model 7: stretch reflex (1 run)"], bp["containers"]  # a tab per model, no tab per run
    m7 = {name: q for name, q in bp["views"] if q and all(p.startswith("/runs/m7_") for p in q)}
    assert set(m7) == {"SE force (N)", "CE force (N)", "total length (mm)", "CE length (mm)",
                       "spindle SE length (mm)", "CE velocity (cm/s)", "Ia firing rate (Hz)", "fv factor (-)",
                       "fl factor (-)"}
    assert m7["SE force (N)"] == ["/runs/m7_f40_ef10/forces/se_force_N"]
    m4 = {name for name, q in bp["views"] if q and all(p.startswith("/runs/m4_") for p in q)}
    assert "spindle SE length (mm)" not in m4 and "Ia firing rate (Hz)" not in m4 and "SE force (N)" in m4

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
    assert {k.rsplit("/", 1)[0] for k in got} == {"/runs/m6_f60_ef2/forces", "/runs/m6_f60_ef2/energy",
                                                  "/runs/m6_f60_ef2_abcdef01/forces", "/runs/m6_f60_ef2_abcdef01/energy"}
    t, v = got["/runs/m6_f60_ef2/forces/spindle_force_N"]
    assert np.array_equal(t, np.arange(0, 2001, 5) * 100_000)
    assert v[:, 0].tobytes() == df.spindle_force_N.to_numpy()[::5].tobytes()
    t, v = got["/runs/m6_f60_ef2_abcdef01/energy/work_ce_J"]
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
    real_popen = recording.viewer.subprocess.Popen

    class FakeViewer:
        def wait(self, timeout=None):
            return 0

        def poll(self):
            return 0

    def fake_popen(cmd, **kwargs):
        if list(cmd[1:3]) == ["rrd", "verify"]:  # the recording is checked for real before it is served
            return real_popen(cmd, **kwargs)
        started.append(cmd)
        return FakeViewer()

    monkeypatch.setattr(recording.viewer.subprocess, "Popen", fake_popen)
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
    marker for Model 9; and no blueprint overrides (the web viewer ingested nothing for minutes
    with the thesis recording's ~1,500 of them)."""
    m1 = [run(1, 100, 0.0, 0.3, o) for o in ((), (("pe_damping", 0.0),), (("muscle_mass", 0.2),),
                                             (("pe_rest_length", 0.03),), (("pe_damping", 500.0),),
                                             (("se_stiffness", 1000.0),))]
    frames = [*m1, run(7, 40, 10.0, 0.3), run(7, 100, 5.0, 0.3), run(9, 100, 1.0, 1.2), run(9, 100, 2.0, 1.2)]
    path = write_recording(frames, tmp_path / "m.rrd")
    rows = blueprint_rows(path)
    assert not any("/ViewContents/overrides/" in e for e in rows)
    views = {e: r["ViewBlueprint:display_name"][0] for e, r in rows.items() if "ViewBlueprint:display_name" in r}
    query = {e: rows[f"{e}/ViewContents"]["ViewContents:query"] for e in views}
    st = styles(path)
    (se,) = [q for e, q in query.items() if views[e] == "SE force (N)" and q[0].startswith("/runs/m1_")]
    assert len(se) == len(m1) and all(p.endswith("/forces/se_force_N") for p in se)
    assert len({tuple(st[p]["colors"]) for p in se}) == len(m1)  # a colour per run
    assert {st[p]["names"][0] for p in se} >= {"100 Hz, ef 0 N", "100 Hz, ef 0 N, pe_damping=0"}
    legend = {e: rows[f"{e}/PlotLegend"]["PlotLegend:visible"][0] for e in views}
    assert sorted(views[e] for e, shown in legend.items() if shown) == ["SE force (N)"] * 3  # first view of each tab
    b0 = frames[1].ce_velocity_cm_s
    assert b0.abs().max() > 300  # the b = 0 run does blow up
    (vel,) = [e for e, q in query.items() if views[e] == "CE velocity (cm/s)" and q[0].startswith("/runs/m1_")]
    lo, hi = rows[f"{vel}/ScalarAxis"]["ScalarAxis:range"][0]
    others = [f.ce_velocity_cm_s for i, f in enumerate(m1) if i != 1]
    assert lo <= min(v.min() for v in others) and hi >= max(v.max() for v in others)  # every other run in view
    assert hi - lo < 0.25 * (b0.max() - b0.min())
    ia = [q for e, q in query.items() if views[e] == "Ia firing rate (Hz)"]
    assert len(ia) == 1 and len(ia[0]) == 2 and all(p.startswith("/runs/m7_") for p in ia[0])  # Model 7 only
    (m9_len,) = [q for e, q in query.items() if views[e] == "total length (mm)" and q[0].startswith("/runs/m9_")]
    assert sum(p.endswith("/release") for p in m9_len) == 2  # a release marker per Model 9 run
    got = read_back(path, with_time=True)
    (t_ns, marker), = [v for k, v in got.items() if k.startswith("/runs/m9_f100_ef1") and k.endswith("/release")]
    m9 = frames[8]
    assert len(t_ns) == 1 and abs(t_ns[0] / 1e9 - 1.0) < 2e-3  # at the release (1 s)
    i = int(np.argmin(np.abs(m9.time_s.to_numpy() - t_ns[0] / 1e9)))
    assert marker[0, 0] == m9.total_length_mm.iloc[i]
