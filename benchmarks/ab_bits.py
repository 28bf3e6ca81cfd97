"""Bit check of two revisions (not a test): hash the samples of many runs so that they can be
compared exactly.  ``python benchmarks/ab_bits.py OUT.json [--quick]`` on each revision, then
``python benchmarks/ab_bits.py --compare A.json B.json``.

Hashed (sha256 of the float64 samples, all columns): the nine models through ``simulate`` at 20,
60 and 100 Hz with 0 and 3.7 N, a single twitch, pe_damping = 500, the integrated reflex phase
(Models 7-8); 22-run batches with all and with 2 columns; ``summarize_batch`` rows; a run in
slices of 777 samples; every run of ``configs/thesis.toml`` and ``configs/quick-release.toml``
(keyed by run id, so a changed id shows too); two reference-solver runs.  ``--quick``: Model 4
only."""
import hashlib
import json
import sys

import numpy as np

import musclepipe as mp
from musclepipe.numerics.batch_summary import summarize_batch
from musclepipe.numerics.sliced import SlicedRun
from musclepipe.pipeline.config import load_config
from musclepipe.pipeline.expand import expand

if sys.argv[1] == "--compare":
    a, b = (json.load(open(p)) for p in sys.argv[2:4])
    differ = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    print(f"{len(a)} / {len(b)} hashes, {len(differ)} differ", *differ[:20], sep="\n")
    sys.exit(1 if differ else 0)
quick = "--quick" in sys.argv
models = [4] if quick else range(1, 10)
H = {}


def h(a):
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()[:24]


def frame_hash(df):
    return h(df.to_numpy(dtype=np.float64))


# per model: frequencies x loads, all columns, through simulate
for m in models:
    for f in (20, 60, 100):
        for load in (0.0, 3.7):
            H[f"sim m{m} f{f} l{load}"] = frame_hash(mp.simulate(m, f, load, 0.6 if not quick else 0.3))
    H[f"sim m{m} twitch"] = frame_hash(mp.simulate(m, 100, 1.0, 0.3, twitch=True))
    H[f"sim m{m} b500"] = frame_hash(mp.simulate(m, 40, 2.0, 0.2, {"pe_damping": 500.0}))
    if m in (7, 8):
        H[f"sim m{m} integrated"] = frame_hash(mp.simulate(m, 40, 10.0, 0.5, reflex_phase="integrated"))
    specs = [mp.RunSpec(f, load) for f in (20, 60, 100) for load in np.linspace(0, 8, 7)]
    specs.append(mp.RunSpec(40, 1.0, {"pe_damping": 500.0}))
    for i, r in enumerate(mp.simulate_batch(m, specs, 0.4)):
        H[f"batch m{m} {i}"] = frame_hash(r.frame) if r.frame is not None else r.error
    for i, r in enumerate(mp.simulate_batch(m, specs, 0.4, columns=["se_force_N", "ce_length_mm"])):
        H[f"batch2 m{m} {i}"] = frame_hash(r.frame) if r.frame is not None else r.error
    for i, r in enumerate(summarize_batch(m, specs, 0.4)):
        H[f"summary m{m} {i}"] = repr(sorted(r.row.items())) if r.row else r.error
    run = SlicedRun(m, 60, 2.0, 0.5)
    H[f"sliced m{m}"] = h(np.concatenate([rows.copy() for _, rows in run.slices(777)], axis=1))

if not quick:
    # every run the thesis config names, through simulate
    for cfg in ("configs/thesis.toml", "configs/quick-release.toml"):
        for run in expand(load_config(cfg)):
            df = mp.simulate(run.model, run.frequency, run.load, run.duration, dict(run.overrides),
                             twitch=run.twitch, end=run.end, reflex_phase=run.reflex_phase)
            H[f"{cfg} {run.run_id}"] = frame_hash(df)
    from musclepipe.numerics.reference import simulate_reference
    H["ref m4"] = frame_hash(simulate_reference(4, 100, 5.0, 0.05))
    H["ref m7"] = frame_hash(simulate_reference(7, 40, 10.0, 0.05))

json.dump(H, open(sys.argv[1], "w"), indent=0, sort_keys=True)
print(len(H), "hashes")
