"""The browser view of a live run or a recording (docs/view.md).

:mod:`.sources` turns a :class:`hapticlab.runtime.live.LiveRun` or a recording
into frames, :mod:`.server` serves them with the page in ``static/``,
:mod:`.cli` is ``hapticlab view`` and the ``--view`` of ``hapticlab run``.
"""
