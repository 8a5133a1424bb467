"""The one progress display: plain log lines off a terminal, a rich bar on one."""
import io
import logging

from oomech.progress import Progress


def test_plain_lines_give_the_time_reached_the_share_and_the_eta(caplog):
    caplog.set_level(logging.INFO, logger="oomech")
    with Progress("simulate compression relaxation", 316.3, "s", stream=io.StringIO(), every=0.0) as p:
        p.update(79.075)
        p.update(316.3)
    lines = [r.getMessage() for r in caplog.records]
    assert lines[0].startswith("simulate compression relaxation: 79.08 / 316.3 s (25.0 %), elapsed")
    assert "ETA" in lines[0] and "(100.0 %)" in lines[1]
    assert p.line(50.0, 10.0) .endswith("elapsed 10 s, ETA 53 s")


def test_plain_lines_are_rate_limited_but_the_last_is_kept(caplog):
    caplog.set_level(logging.INFO, logger="oomech")
    with Progress("campaign", 10, "runs", stream=io.StringIO(), every=3600.0) as p:
        for k in range(1, 11):
            p.update(k)
    assert [r.getMessage().split(" (")[0] for r in caplog.records] == ["campaign: 1 / 10 runs", "campaign: 10 / 10 runs"]


def test_a_total_learned_late_and_no_total_at_all(caplog):
    caplog.set_level(logging.INFO, logger="oomech")
    p = Progress("surrogate train", None, "epochs", stream=io.StringIO(), every=0.0)
    p.update(3)
    p.update(4, "loss 1e-3", total=8)
    msgs = [r.getMessage() for r in caplog.records]
    assert msgs[0].startswith("surrogate train: 3 epochs, elapsed") and "ETA" not in msgs[0]
    assert msgs[1].startswith("surrogate train: 4 / 8 epochs (50.0 %)") and msgs[1].endswith("; loss 1e-3")


def test_on_a_terminal_a_rich_bar_is_drawn():
    import pytest
    pytest.importorskip("rich")
    out = io.StringIO()
    with Progress("simulate", 10.0, "s", stream=out, terminal=True) as p:
        p.update(5.0)
    text = out.getvalue()
    assert "simulate" in text and "10" in text


def test_a_resumed_job_estimates_from_this_run_s_rate_only():
    """1000 runs, 900 done before a restart, 10 more in 100 s: 90 left at 10 s each, 900 s
    (the whole count's rate, 910 runs in 100 s, would say 10 s)."""
    p = Progress("campaign", 1000, "runs", stream=io.StringIO())
    p.update(900, start=900)
    assert p.line(910, 100.0).endswith("ETA 900 s")
