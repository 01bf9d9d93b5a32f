"""Former name of :mod:`cosim.common.signals`, kept for the modules that still import it
(:mod:`cosim.common.scratch`, :mod:`cosim.batch.split_format`)."""

from cosim.common.signals import STOP_SIGNALS, BatchInterrupt, deferred_sigint

__all__ = ["STOP_SIGNALS", "BatchInterrupt", "deferred_sigint"]
