"""Names of the authority test's verdicts and of its record (:mod:`cosim.study.authority`).

Kept apart from the test itself (which needs the vehicle core and scipy) so that writers of
tables (:mod:`cosim.study.montecarlo`, :mod:`cosim.study.envelope.severity`) can name the columns
without importing it.
"""

from __future__ import annotations

#: No trim within the effective actuator limits for a sustained time before the point of no
#: return.
AUTHORITY_LIMITED = "authority-limited"
#: A trim within the limits existed up to the point of no return; the controller did not reach it.
CONTROLLER_LOST = "controller-lost"
#: A lost run whose test could not be made (the reason is under ``authority_error``).
UNTESTED = "untested"
#: Keys of :func:`cosim.study.authority.authority_record`: the verdict, the point of no return
#: [s], the longest time without a trim within the limits on the 10 s before it [s], the
#: smallest static margins there (elevator in deg, engine in Phi units), and the recovery
#: attempt's outcome (``holds`` or ``lost at T s``).
RECORD_KEYS = ("authority", "t_no_return", "no_trim_s", "elevator_margin_min_deg",
               "engine_margin_min", "recovery")
