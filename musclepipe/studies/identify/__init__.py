"""fv identified from quick-release trials, the muscle's parameters unknown.

``identify(trials)`` fits Model 9 (§4.3.9) to measured total length and tendon force by weighted
output-error least squares (:mod:`.fit`), with intervals that hold under correlated residuals and
a fit check (:mod:`.residuals`); :mod:`.forms` chooses the fv form (:mod:`.fvform`);
:mod:`.rigfile` reads a rig's own export; ``write_outputs`` writes fv.csv, parameters.csv,
correlation.csv, trials.csv, forms.csv, summary.txt, summary.json and fit.png (:mod:`.outputs`).  :mod:`.search` designs a protocol for it
by the fit's Fisher information (:mod:`.design`, :mod:`.protocol`; ``musclepipe identify-design``).  ``docs/identify.md`` says what the
method is given and how well it does.
"""

from musclepipe.studies.identify.fit import identify
from musclepipe.studies.identify.identification import Identification
from musclepipe.studies.identify.prior import Prior, default_prior, load_prior
from musclepipe.studies.identify.trials import Trial, read_trials

__all__ = ["Identification", "Prior", "Trial", "default_prior", "identify", "load_prior", "read_trials"]
