"""The ``[sensitivity]`` TOML config of ``musclepipe sensitivity`` -> a validated :class:`StudyConfig`.

Shape::

    [sensitivity]
    name = "m1-gain-tendon-damper"   # default: the file's stem
    model = 1                        # one value or a list: indices per model,
    frequency = 100                  #   per frequency
    load = 0.0                       #   and per load (N)
    duration = 1.0                   # s; optional (default: the thesis's per model)
    substeps = 1                     # RK4 steps per 1e-4 s; optional (default: from the parameters)
    method = "sobol"                 # "sobol" (Saltelli sampling, with S2) or "morris"
    samples = 1024                   # Sobol: base sample N, a power of 2 (N*(2D+2) runs);
                                     # Morris: trajectories r (r*(D+1) runs)
    second_order = true              # Sobol: S2 too (false: N*(D+2) runs)
    levels = 4                       # Morris: grid levels
    seed = 0                         # sampler and bootstrap seed
    outputs = ["saturation_point_N", "ending_point_mm"]   # summary columns
    [sensitivity.parameters]         # parameter = [low, high] (uniform), or {relative = 0.2}:
    newtons_per_gram = [0.009, 0.011]  # the thesis value +-20 %
    se_stiffness = {relative = 0.2}

Every problem raises :class:`~musclepipe.errors.InputError` with one line.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from musclepipe.errors import InputError
from musclepipe.model.parameters import BY_NAME, resolve, unknown_name_error
from musclepipe.numerics.summary import RESULT_COLUMNS
from musclepipe.pipeline.axes import CHECKS, axis, suggest, type_name
from musclepipe.pipeline.shipped import not_found_hint
from musclepipe.pipeline.shipped import resolve as resolve_config

METHODS = ("sobol", "morris")
KEYS = ("name", "description", "model", "frequency", "load", "duration", "substeps", "method", "samples",
        "second_order", "levels", "seed", "outputs", "parameters")
#: the summary columns an index can be computed of (numbers, not the config or the reason text)
OUTPUTS = tuple(c.name for c in RESULT_COLUMNS if c.type.startswith(("float", "int")) and c.name != "stimulus_count")
#: outputs measured by some models only (NaN elsewhere): skipped for the other models
ONLY_FOR = {"ia_mean_hz": (7, 8), "ia_max_hz": (7, 8), "release_force_ratio": (9,), "release_velocity_cm_s": (9,),
            "release_ce_length_mm": (9,), "release_ce_shortening_50ms_mm": (9,)}


@dataclass(frozen=True)
class StudyConfig:
    """A sensitivity study.  ``parameters``: (name, low, high), uniform on [low, high]; any names
    (a test function's too) when the study is not run on the simulator."""

    name: str
    parameters: tuple[tuple[str, float, float], ...]
    outputs: tuple[str, ...]
    method: str = "sobol"
    samples: int = 1024
    second_order: bool = True
    levels: int = 4
    seed: int = 0
    models: tuple[int, ...] = (1,)
    frequencies: tuple[int, ...] = (100,)
    loads: tuple[float, ...] = (0.0,)
    duration: float | None = None
    substeps: int | None = None  # RK4 steps per 1e-4 s; None: from each point's parameters
    description: str = ""
    path: str | None = None
    source_sha256: str | None = None
    #: which of model/frequency/load the config gave as a list: those are columns of the tables
    listed: tuple[str, ...] = ()

    @property
    def names(self) -> list[str]:
        return [p[0] for p in self.parameters]

    def outputs_for(self, model: int) -> tuple[str, ...]:
        return tuple(o for o in self.outputs if model in ONLY_FOR.get(o, (model,)))


def nearest_power_of_2(n: int) -> int:
    if n <= 1:
        return 2
    lo = 1 << (n.bit_length() - 1)
    return lo if n - lo < 2 * lo - n else 2 * lo


def load_study(path: str | Path) -> StudyConfig:
    """Read and validate a ``[sensitivity]`` TOML file."""
    p = resolve_config(path)  # a shipped name (sensitivity-thesis) is the package's copy
    try:
        raw_bytes = p.read_bytes()
    except FileNotFoundError:
        raise InputError(f"config file {str(p)!r} not found{not_found_hint(p)}") from None
    except OSError as exc:
        raise InputError(f"cannot read config {str(p)!r}: {exc.strerror or exc}") from None
    try:
        raw = tomllib.loads(raw_bytes.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"{p}: malformed TOML: {exc}") from None
    try:
        return study_from_dict(raw, default_name=p.stem, path=str(p), source_sha256=hashlib.sha256(raw_bytes).hexdigest())
    except InputError as exc:
        raise InputError(f"{p}: {exc}") from None


def study_from_dict(raw: dict, *, default_name: str = "sensitivity", path: str | None = None,
                    source_sha256: str | None = None) -> StudyConfig:
    extra = [k for k in raw if k != "sensitivity"]
    if extra or not isinstance(raw.get("sensitivity"), dict):
        raise InputError("everything goes under a [sensitivity] table" + (f" (unknown key {extra[0]!r})" if extra else ""))
    s = raw["sensitivity"]
    for k in s:
        if k not in KEYS:
            hint = suggest(k, KEYS) or ("; parameters go in [sensitivity.parameters]" if k in BY_NAME else "")
            raise InputError(f"unknown key sensitivity.{k}{hint}")
    listed = tuple(k for k in ("model", "frequency", "load") if isinstance(s.get(k), list))
    models = axis("sensitivity.model", s.get("model", 1), CHECKS["models"][0], integer=True)
    freqs = axis("sensitivity.frequency", s.get("frequency", 100), CHECKS["frequencies"][0], integer=True)
    loads = axis("sensitivity.load", s.get("load", 0.0), CHECKS["loads"][0])
    duration = None if "duration" not in s else axis("sensitivity.duration", s["duration"], CHECKS["duration"][0])
    substeps = None if "substeps" not in s else axis("sensitivity.substeps", s["substeps"], CHECKS["substeps"][0])
    for key, v in (("duration", duration), ("substeps", substeps)):
        if v is not None and len(v) != 1:
            raise InputError(f"sensitivity.{key} takes one value")
    method = s.get("method", "sobol")
    if method not in METHODS:
        raise InputError(f"sensitivity.method = {method!r} is not one of {', '.join(METHODS)}{suggest(str(method), METHODS)}")
    samples = _whole("samples", s.get("samples", 1024 if method == "sobol" else 32), 2)
    if method == "sobol" and samples & (samples - 1):
        raise InputError(f"sensitivity.samples = {samples} is not a power of 2 (Sobol sampling needs one); "
                         f"the nearest is {nearest_power_of_2(samples)}")
    levels = _whole("levels", s.get("levels", 4), 2)
    seed = _whole("seed", s.get("seed", 0), 0)
    second = s.get("second_order", True)
    if not isinstance(second, bool):
        raise InputError(f"sensitivity.second_order = {second!r} must be true or false")
    name = s.get("name", default_name)
    if not isinstance(name, str) or not name or any(c in name for c in "/\\ "):
        raise InputError(f"sensitivity.name = {name!r} must be a non-empty name without spaces or slashes")
    outputs = _outputs(s.get("outputs"), models)
    params = _parameters(s.get("parameters"))
    return StudyConfig(name=name, parameters=params, outputs=outputs, method=method, samples=samples,
                       second_order=second, levels=levels, seed=seed, models=models, frequencies=freqs, loads=loads,
                       duration=None if duration is None else duration[0],
                       substeps=None if substeps is None else substeps[0], description=str(s.get("description", "")),
                       path=path, source_sha256=source_sha256, listed=listed)


def _whole(key: str, v, minimum: int) -> int:
    if isinstance(v, float) and v.is_integer():  # TOML's 1e8 is a float: the whole number it names
        v = int(v)
    if not isinstance(v, int) or isinstance(v, bool) or v < minimum:
        raise InputError(f"sensitivity.{key} = {v!r} must be a whole number >= {minimum}")
    return v


def _outputs(raw, models) -> tuple[str, ...]:
    if raw is None:
        raise InputError("sensitivity.outputs is missing (a list of summary columns, e.g. [\"saturation_point_N\"])")
    vals = [raw] if isinstance(raw, str) else raw
    if not isinstance(vals, list) or not vals:
        raise InputError("sensitivity.outputs must be a non-empty list of summary columns")
    for o in vals:
        if not isinstance(o, str) or o not in OUTPUTS:
            raise InputError(f"sensitivity.outputs: unknown output {o!r}{suggest(str(o), OUTPUTS)} "
                             f"(summary columns: {', '.join(OUTPUTS)})")
        if not set(models) & set(ONLY_FOR.get(o, models)):
            only = ", ".join(map(str, ONLY_FOR[o]))
            raise InputError(f"sensitivity.outputs: {o!r} is measured for model(s) {only} only, not for "
                             f"model {', '.join(map(str, models))}")
    if len(set(vals)) != len(vals):
        raise InputError("sensitivity.outputs names an output twice")
    return tuple(vals)


def _parameters(raw) -> tuple[tuple[str, float, float], ...]:
    if not isinstance(raw, dict):
        raise InputError("[sensitivity.parameters] is missing: parameter = [low, high] or {relative = 0.2}")
    out = []
    for name, spec in raw.items():
        loc = f"sensitivity.parameters.{name}"
        if name not in BY_NAME:
            raise InputError(f"{loc}: {unknown_name_error(name)}")
        p = BY_NAME[name]
        if p.integer:
            raise InputError(f"{loc}: {name} takes whole numbers; a sensitivity study samples continuous ranges")
        if isinstance(spec, dict):
            if set(spec) != {"relative"} or not isinstance(spec["relative"], (int, float)) or isinstance(spec["relative"], bool):
                raise InputError(f"{loc} must be [low, high] or {{relative = FRACTION}}, got {spec!r}")
            rel = float(spec["relative"])
            if not 0 < rel < math.inf:
                raise InputError(f"{loc}.relative = {rel!r} must be > 0")
            if p.value == 0:
                raise InputError(f"{loc}: the thesis value is 0, so a relative range is empty; give [low, high]")
            low, high = sorted((p.value * (1 - rel), p.value * (1 + rel)))
        elif isinstance(spec, list) and len(spec) == 2 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in spec):
            low, high = float(spec[0]), float(spec[1])
        else:
            raise InputError(f"{loc} must be [low, high] or {{relative = FRACTION}}, got {type_name(spec)} {spec!r}")
        if not (math.isfinite(low) and math.isfinite(high)):
            raise InputError(f"{loc} = [{low!r}, {high!r}] must be finite")
        if low >= high:
            raise InputError(f"{loc} = [{low:g}, {high:g}]: low must be below high")
        for v in (low, high):  # the domains are half-lines, so the ends decide for the interval
            try:
                resolve({name: v})
            except InputError as exc:
                raise InputError(f"{loc} = [{low:g}, {high:g}] leaves the parameter's domain: {exc}") from None
        out.append((name, low + 0.0, high + 0.0))
    if len(out) < 2:
        raise InputError(f"[sensitivity.parameters] gives {len(out)} parameter(s); a sensitivity study needs at least 2")
    return tuple(out)
