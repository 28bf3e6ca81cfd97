"""Choosing the fv form: ``table``, ``hill``, ``spline`` (:mod:`.fvform`) or ``auto``.

``auto`` fits every form and keeps the one with the lowest BIC among those that pass the fit
check (all of them when none does): BIC = SSR + k ln N on the whitened residuals (with the noise
levels known, -2 log L is the SSR up to a constant), k the unknowns the explored velocities
reach (for the spline, those of the knots its cross-validation chose, :mod:`.splinecv`), N the
fitted samples.  BIC rather than leave-one-trial-out prediction error because it needs one fit per form
where leave-one-trial-out needs one per form and trial (7 x the time on the thesis protocol);
its penalty, ln N ~ 10 a parameter, is far below what a form that cannot take the muscle's fv
costs in SSR (hundreds at 1 um, 1 % noise), so the choice is made by the misfit, not the count.
Every form's score goes to forms.csv.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from musclepipe.errors import InputError
from musclepipe.studies.identify.fit import identify
from musclepipe.studies.identify.identification import Identification
from musclepipe.studies.identify.fvform import FORMS
from musclepipe.studies.identify.prior import Prior, default_prior

CHOICES = (*FORMS, "auto")


def parse_form(form: str | None, velocities: str | None) -> tuple[str | None, tuple[float, ...] | None]:
    """The ``--fv-form`` and ``--velocities`` options, checked (one-line InputError)."""
    if form is not None and form not in CHOICES:
        raise InputError(f"--fv-form {form!r} is not one of {', '.join(CHOICES)}")
    if velocities is None:
        return form, None
    try:
        v = tuple(float(p) for p in velocities.split(",") if p.strip())
    except ValueError:
        raise InputError(f"--velocities {velocities!r}: expected comma-separated numbers (cm/s)") from None
    if not v or not all(np.isfinite(v)) or any(b <= a for a, b in zip(v, v[1:])):
        raise InputError(f"--velocities {velocities!r}: expected finite numbers (cm/s), strictly increasing")
    return form, v


def identify_forms(trials, prior: Prior | None = None, form: str | None = None, **kw) -> Identification:
    """:func:`~musclepipe.studies.identify.fit.identify` with the fv form ``form`` (None: the
    prior's), or every form and the BIC's choice for ``"auto"`` (module doc)."""
    prior = default_prior() if prior is None else prior
    names = FORMS if form == "auto" else (form or prior.form,)
    fits = [identify(trials, dataclasses.replace(prior, form=n), **kw) for n in names]
    scores = [r.score() for r in fits]
    pool = [i for i, s in enumerate(scores) if s["fit_ok"]] or list(range(len(fits)))
    best = min(pool, key=lambda i: scores[i]["bic"])
    for i, s in enumerate(scores):
        s["chosen"] = i == best
    res = fits[best]
    return dataclasses.replace(res, fv=dataclasses.replace(res.fv, forms=tuple(scores)))
