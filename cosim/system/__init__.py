"""The system a run simulates, as data: read and checked before anything runs.

- :mod:`cosim.system.ssp`: an SSP 1.0 archive or a bare SSD into a ``SystemDescription``.
- :mod:`cosim.system.declarations`: what the master learns of a unit without naming it (timing,
  core block; ``unit.toml`` through :mod:`unitdecl`).
- :mod:`cosim.system.archives`: inputs bounded before they are unpacked (regular files, sizes,
  member counts), zip access in one place.
- :mod:`cosim.system.unpack_cache`: each archive unpacked once per user, checked before reuse.
"""
