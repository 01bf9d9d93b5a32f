"""Names of the authority test's verdicts and of its record (:mod:`cosim.study.authority`).

Kept apart from the test itself (which needs the vehicle core and scipy) so that writers of
tables (:mod:`cosim.study.montecarlo`, :mod:`cosim.study.envelope.severity`) can name the columns
without importing it.
"""

from __future__ import annotations

#: No trim within the effective actuator limits at any sample of the second before the loss.
AUTHORITY_LIMITED = "authority-limited"
#: A trim within the limits existed in that second; the controller did not reach it.
CONTROLLER_LOST = "controller-lost"
#: A lost run whose test could not be made (the reason is under ``authority_error``).
UNTESTED = "untested"
#: Keys of :func:`cosim.study.authority.authority_record`: the verdict, then the static margins
#: at the loss and their smallest values over the preceding 10 s (elevator in deg, engine in
#: Phi units).
RECORD_KEYS = ("authority", "elevator_margin_at_loss_deg", "engine_margin_at_loss",
               "elevator_margin_min_10s_deg", "engine_margin_min_10s")
