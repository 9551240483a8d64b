"""progress.Progress on a terminal: nothing is drawn before the bar's delay, a label
included (tqdm's refresh draws at once, whatever its delay)."""

from __future__ import annotations

import io

from hapticlab import progress


class Terminal(io.StringIO):
    """A stderr that says it is a terminal and keeps what was written."""

    def isatty(self) -> bool:
        return True


def test_a_label_draws_nothing_before_the_terminal_delay(monkeypatch):
    err = Terminal()
    monkeypatch.setattr("sys.stderr", err)
    monkeypatch.delenv("HAPTICLAB_PROGRESS", raising=False)
    progress.set_quiet(False)
    assert progress.TERMINAL_DELAY_S >= 0.5  # far longer than the lines below take
    with progress.Progress(2, "work", unit="step") as bar:
        bar.label("first step")
        bar.update("second step")
        assert err.getvalue() == ""  # a command ending now printed no bar
    monkeypatch.setattr(progress, "TERMINAL_DELAY_S", 0.0)
    with progress.Progress(2, "work", unit="step") as bar:
        bar.label("due at once")
        assert "due at once" in err.getvalue()
