"""The stages of ``musclepipe reproduce`` (``make reproduce``): each a ``musclepipe`` command line
and the stages whose files it reads.  The report's provenance names these same commands.

``{data}`` and ``{out}`` stand for the data directory and the report folder.  Every sweep is a
no-op once its runs are in ``{data}``; the thesis sweep also writes the rerun recording.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Stage:
    name: str
    args: tuple[str, ...]  # after ``musclepipe``, with {data} and {out}
    after: tuple[str, ...] = ()  # stages that write what this one reads

    def argv(self, data: str, out: str) -> list[str]:
        return [a.format(data=data, out=out) for a in self.args]


_SWEEPS = ("sweep-thesis", "sweep-quick-release", "sweep-figures")

#: In an order that runs them (each after the ones it needs); ``compile`` goes first so that the
#: stages running side by side load numba's cache instead of compiling the same kernels twice.
STAGES: tuple[Stage, ...] = (
    Stage("compile", ("compile",)),
    Stage("sweep-thesis", ("sweep", "thesis", "--data", "{data}", "--rrd", "{out}/thesis.rrd"), ("compile",)),
    Stage("sweep-quick-release", ("sweep", "quick-release", "--data", "{data}"), ("compile",)),
    Stage("sweep-figures", ("sweep", "figures", "--data", "{data}"), ("compile",)),
    Stage("claims", ("tables", "--claims", "--data", "{data}", "--out", "{out}/claims.md", "--csv", "{out}/claims.csv"),
          ("sweep-thesis",)),
    Stage("analyze", ("analyze", "--data", "{data}"), ("sweep-thesis",)),
    Stage("compare", ("compare", "--data", "{data}", "--out", "{out}/comparison.csv"), ("analyze",)),
    Stage("quick-release", ("quick-release", "--data", "{data}", "--out", "{out}"), ("sweep-quick-release",)),
    Stage("figures", ("figures", "--data", "{data}", "--out", "{out}/figures"), _SWEEPS),
    Stage("sensitivity", ("sensitivity", "sensitivity-thesis", "--data", "{data}/sensitivity", "--out",
                          "{out}/sensitivity"), ("compile",)),
    Stage("identify-design", ("identify-design", "--out", "{out}/identify-design"), ("compile",)),
    Stage("report", ("report", "--data", "{data}", "--out", "{out}", "--comparison", "{out}/comparison.csv",
                     "--claims", "{out}/claims.csv", "--quick-release", "{out}"),
          ("claims", "compare", "quick-release", "figures", "sensitivity", "identify-design")),
)


def provenance_line(data: str = "data", out: str = "reports") -> str:
    """Every command of ``musclepipe reproduce``, in order, as one Markdown line."""
    return "; ".join(f"`musclepipe {' '.join(s.argv(data, out))}`" for s in STAGES)
