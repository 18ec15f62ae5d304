"""Progress off a terminal: a long stage run into a log file still says how far it is."""

from __future__ import annotations

import io

from rich.console import Console

import retinakit.progress as progress


def _log_console(monkeypatch) -> io.StringIO:
    out = io.StringIO()
    monkeypatch.setattr(progress, "console", Console(file=out, force_terminal=False, width=200))
    monkeypatch.setattr(progress, "LOG_EVERY_S", 0.0)  # a line at every step
    return out


def test_off_a_terminal_a_bar_writes_plain_lines_with_count_rate_and_status(monkeypatch):
    out = _log_console(monkeypatch)
    with progress.progress_bar(4, "collect", unit="img") as bar:
        bar.status("episode 1")
        for _ in range(4):
            bar.advance()
    lines = out.getvalue().splitlines()
    plain = [line for line in lines if line.startswith("collect: ")]
    assert [line.split(",")[0] for line in plain] == [
        "collect: 1/4 (25%)", "collect: 2/4 (50%)", "collect: 3/4 (75%)", "collect: 4/4 (100%)"]
    assert all("elapsed 0:00:0" in line and line.endswith("episode 1") for line in plain)
    assert "img/s" in plain[-1]  # a rate once there are two points
    assert "\x1b" not in out.getvalue()  # no terminal control codes in a log


def test_open_ended_bars_log_their_count_and_disabled_bars_log_nothing(monkeypatch):
    out = _log_console(monkeypatch)
    with progress.progress_bar(None, "train", unit="step") as bar:
        bar.update(7)
    assert out.getvalue().splitlines()[0].startswith("train: 7, ")
    out.truncate(0)
    out.seek(0)
    with progress.progress_bar(3, "quiet", disable=True) as bar:
        bar.advance(3)
    assert out.getvalue() == ""


def test_lines_come_at_most_every_log_interval(monkeypatch):
    out = _log_console(monkeypatch)
    monkeypatch.setattr(progress, "LOG_EVERY_S", 3600.0)
    with progress.progress_bar(100, "convert") as bar:
        for _ in range(100):
            bar.advance()
    lines = [line for line in out.getvalue().splitlines() if line.startswith("convert: ")]
    assert [line.split(",")[0] for line in lines] == ["convert: 100/100 (100%)"]  # the end's


def test_a_first_signal_asks_for_a_stop_a_second_interrupts_at_once(monkeypatch):
    import os
    import signal

    import pytest

    from tests.killing import sigint_handled

    out = _log_console(monkeypatch)
    with sigint_handled():  # Ctrl-C handled, however the suite was launched
        before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
        with progress.stop_at_safe_point() as stop:
            assert not stop.requested
            os.kill(os.getpid(), signal.SIGTERM)  # the handler runs before the next line
            assert stop.requested
            assert "stopping after this step" in out.getvalue()
            with pytest.raises(progress.Interrupted):
                os.kill(os.getpid(), signal.SIGINT)
        assert {sig: signal.getsignal(sig) for sig in before} == before


def test_a_job_started_with_ctrl_c_ignored_keeps_ignoring_it_and_stops_on_sigterm(monkeypatch):
    """A background job (`cmd &`: SIGINT ignored) is not for the terminal's Ctrl-C."""
    import os
    import signal

    from tests.killing import sigint_handled

    _log_console(monkeypatch)
    with sigint_handled(signal.SIG_IGN):
        with progress.stop_at_safe_point() as stop:
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGINT)
            assert not stop.requested
            os.kill(os.getpid(), signal.SIGTERM)
            assert stop.requested
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN


def test_a_bar_advanced_once_shows_the_runs_mean_rate(monkeypatch):
    import re
    import time

    out = io.StringIO()
    monkeypatch.setattr(progress, "console", Console(file=out, force_terminal=False, width=200))
    with progress.progress_bar(4, "evaluate", unit="episodes") as bar:
        time.sleep(0.2)
        bar.advance(4)  # e.g. one range of episodes from a worker
    rate = re.search(r"([\d,.]+) episodes/s", out.getvalue())
    assert rate is not None, out.getvalue()
    # 4 episodes in at least 0.2 s: at most 20 a second (not a burst's rate of ~10^5).
    assert 0 < float(rate.group(1).replace(",", "")) <= 20
