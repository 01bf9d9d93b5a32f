"""What every layer of the master shares; imports nothing of the master.

- :mod:`cosim.common.types`: ``RunSpec``, ``RunResult``, ``ConfigError``, ``StartValue``, the
  divergence envelope's checks, the engine and scheme names, the FMI integer range.
- :mod:`cosim.common.signals`: stop signals recorded (``STOP``), never raised from a handler;
  exit status ``128 + signum``.
- :mod:`cosim.common.scratch`: the batch's private temporary root (``ScratchRoot``).
- :mod:`cosim.common.files`: atomic writes, CSV text, JSON-ready values, tool versions.
"""
