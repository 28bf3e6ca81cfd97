"""The kernel call alone (not a test): ``run_lanes`` of ``simulate(4, 100, 5.0, 2.0)``'s inputs,
all 19 columns, best and median of 40 calls, without the checks and the DataFrame.  Run it on two
revisions in turn, e.g. ``PYTHONPATH=DIR python benchmarks/ab_kernel.py`` with DIR holding the
other revision's ``musclepipe/`` (``git archive main musclepipe | tar -x -C DIR``); alternate
the two a few times, the machine being shared.  Works with the option-object API and the one
before it."""
import time, sys
import numpy as np, musclepipe as mp
from musclepipe.numerics import solve, buffers
mp.simulate(4, 100, 5.0, 0.01)
new = hasattr(solve, "SimOptions")
if new:
    from musclepipe.numerics.options import SimOptions
    o = SimOptions(duration=2.0)
    setup, spec, p, n = solve.prepare_single(4, 100, 5.0, None, o); cols = o.columns
    args, _ = solve.kernel_inputs(setup, [spec], [p], None, n, cols)
else:
    setup, spec, p, sub, cols, n = solve.prepare_single(4, 100, 5.0, 2.0, None, False, None, solve.ReflexPhase.PRODUCT, None, None, None)
    args, _ = solve.kernel_inputs(setup, [spec], [p], None, n, cols)
out = np.empty((1, len(cols), n))
output = args[5]._replace(out=out); args = (*args[:5], output)
from musclepipe.numerics import lanes
best = 1e9; ts = []
for _ in range(40):
    span = solve.new_span(args, 0, n)
    t0 = time.perf_counter(); lanes.run_lanes(*args, span); dt = time.perf_counter() - t0
    best = min(best, dt); ts.append(dt)
print(("state" if new else "main "), f"kernel best {best*1e3:.3f} ms median {np.median(ts)*1e3:.3f} ms")
