"""What :func:`~musclepipe.studies.identify.fit.identify` found, in small frozen parts composed
by value: the fv estimate, the noise and the fit check, the covariance, the fit itself, and what
became of the prior.  Each is built once, by keyword; :mod:`.outputs` writes them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from musclepipe.studies.identify import residuals as rs
from musclepipe.studies.identify.forward import Simulated
from musclepipe.studies.identify.prior import Prior
from musclepipe.studies.identify.trials import Trial


@dataclass(frozen=True, eq=False)
class FvEstimate:
    """fv/fv(0) where it is reported, its sd, which velocities are claimed identified, and the
    form that gave it."""

    nodes: np.ndarray  # the reported velocities (cm/s)
    ratios: np.ndarray  # fv/fv(0) there
    sd: np.ndarray
    identified: np.ndarray
    explored: tuple[float, float]  # filtered CE velocity the fitted runs explore (cm/s)
    form: str
    #: every form tried (``--fv-form auto``), or none: name, unknowns, SSR, BIC, fit_ok, chosen
    forms: tuple[dict, ...] = ()
    #: the spline form's candidates (:mod:`.splinecv`): knots, unknowns, SSR, score, fit check, chosen
    spline_cv: tuple[dict, ...] = ()


@dataclass(frozen=True, eq=False)
class NoiseCheck:
    """The noise levels, the residuals against them, and the fit check (:mod:`.residuals`)."""

    levels: tuple[float, float]  # (length mm, force N) standard deviations
    given: bool  # by the user (else estimated from the hold)
    ratio_to_noise: float
    by_signal: tuple[float, float]  # (length, force) rms whitened residual
    #: per trial and channel ("length", "force"): residual autocorrelation at residuals.LAGS
    acf: tuple[tuple[str, str, np.ndarray], ...]
    lags: tuple[int, ...]  # Newey-West bandwidth per trial
    checks: tuple[rs.ChannelCheck, ...]

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)


@dataclass(frozen=True, eq=False)
class Covariance:
    """The unknowns' covariance (NaN rows/columns for those the data do not reach)."""

    cov: np.ndarray
    cov_iid: np.ndarray  # s^2 (J^T J)^-1 beside it, for comparison
    kind: str  # "prewhitened", "hac" or "iid": which one ``cov`` is


@dataclass(frozen=True, eq=False)
class FitRecord:
    """The fit: the unknowns' names and values, the simulation there, what it cost."""

    names: tuple[str, ...]
    x: np.ndarray
    sim: Simulated
    starts: tuple[float, ...]  # cost of every start
    seconds: float
    evaluations: int  # simulate_batch calls
    reached: int  # unknowns the explored velocities reach (the BIC's k)


@dataclass(frozen=True, eq=False)
class PriorOutcome:
    """The prior as finally fitted and where the parameters ended in it."""

    prior: Prior
    parameters: dict[str, tuple[float, float, float]]  # name -> (estimate, sd, nominal) physical
    bounds: dict[str, tuple[float, float]]  # name -> (low, high) physical
    on_bound: dict[str, bool]
    widened: tuple[str, ...] = ()  # what the prior widening did, one line each


@dataclass(frozen=True, eq=False)
class Identification:
    """What :func:`~musclepipe.studies.identify.fit.identify` found."""

    frequency: int
    trials: tuple[Trial, ...]
    fv: FvEstimate
    check: NoiseCheck
    uncertainty: Covariance
    fitted: FitRecord
    outcome: PriorOutcome

    @property
    def fits(self) -> bool:
        return self.check.ok

    def score(self) -> dict:
        """The form's score (:mod:`.forms`): BIC = SSR + k ln N on the whitened residuals."""
        r = self.fitted.sim.residuals
        k = self.fitted.reached
        ssr = float(r @ r)
        return {"form": self.fv.form, "unknowns": k, "samples": int(r.size), "ssr": ssr,
                "bic": ssr + k * float(np.log(r.size)), "residual_to_noise": self.check.ratio_to_noise,
                "fit_ok": bool(self.fits), "chosen": True}

    def warning(self) -> str | None:
        if self.fits:
            return None
        worst = max(self.check.checks, key=lambda c: max(c.z_variance, c.z_low_frequency))
        return (f"warning: the model does not fit these data ({worst.channel}: variance z {worst.z_variance:.3g}, "
                f"low-frequency z {worst.z_low_frequency:.3g} > {rs.Z_MISFIT:.3g}; residual/noise "
                f"{self.check.ratio_to_noise:.3g}): its structure, fv form or fixed parameters differ from the "
                "muscle's, so no fv node is claimed identified")
