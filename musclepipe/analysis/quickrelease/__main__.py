"""``python -m musclepipe.analysis.quickrelease [DIR] [--data DATA]``: write the quick-release files
into DIR (default ``reports``) from the runs of DATA (default ``data``, swept with
``configs/quick-release.toml``) and print their paths (the Makefile's ``quick-release`` step).
Bad input (a run not swept yet) is one line on stderr and exit 2."""

import argparse
import sys

from musclepipe.analysis.quickrelease.outputs import write_report
from musclepipe.errors import InputError

parser = argparse.ArgumentParser(prog="python -m musclepipe.analysis.quickrelease")
parser.add_argument("out", nargs="?", default="reports", help="folder for the CSVs and the notes")
parser.add_argument("--data", default="data", help="data directory swept with configs/quick-release.toml")
args = parser.parse_args()
try:
    paths = write_report(args.out, args.data)
except InputError as exc:
    print(f"error: {exc}", file=sys.stderr)
    sys.exit(2)
print("\n".join(str(p) for p in paths.values()))
