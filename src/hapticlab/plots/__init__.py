"""Figures a person reads: compare's scenarios, a run, a Bode plot, a Z-width map.

Each module builds a :class:`matplotlib.figure.Figure` on matplotlib's Agg
canvas (no pyplot, no global backend: the STYLE rule that only the command
line chooses a backend holds) and returns it, so that tests read the real
artists; ``save_figure`` writes it. matplotlib is imported inside the
functions: importing hapticlab never pays for it.

- :mod:`.style`: distinct curve styles, the unstable style, legends outside the
  data, clipping runaways, shading flags, saving;
- :mod:`.compare_plot`: one scenario of ``hapticlab compare``, a panel per family;
- :mod:`.run_plot`: one run (``hapticlab simulate --plot``);
- :mod:`.bode_plot`: ``hapticlab impedance --plot``;
- :mod:`.zwidth_plot`: ``hapticlab zwidth --plot``.
"""
