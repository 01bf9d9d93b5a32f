"""A batch's output and how it ended.

- :mod:`cosim.batch.output_dir`: ``BatchOutput``: ``--out`` ownership (the marker), the lock,
  staging, carry-over of foreign files, the commit that replaces the batch's files at once.
- :mod:`cosim.batch.outcome`: ``BatchOutcome`` (exit status and last line of every batch kind)
  and ``Attempt`` (a stop or an error while runs execute).
"""
