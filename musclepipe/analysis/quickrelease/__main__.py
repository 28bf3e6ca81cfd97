"""``python -m musclepipe.analysis.quickrelease [DIR]``: write the quick-release files into DIR
(default ``reports``) and print their paths (the Makefile's ``quick-release`` step)."""

import sys

from musclepipe.analysis.quickrelease.outputs import write_report

print("\n".join(str(p) for p in write_report(sys.argv[1] if len(sys.argv) > 1 else "reports").values()))
