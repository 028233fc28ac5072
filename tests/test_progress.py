"""icrcage.progress: done/total, rate and ETA in the log, at most one line per interval."""

import logging

import pytest

from icrcage.progress import Progress, duration


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_duration_reads_as_a_person_would():
    assert [duration(s) for s in (0, 0.44, 9.96, 42.4, 245, 7380, float("inf"))] == \
        ["0.0 s", "0.4 s", "10 s", "42 s", "4 min 05 s", "2 h 03 min", "?"]


def test_lines_at_a_bounded_rate_with_rate_and_eta(caplog):
    clock = Clock()
    log = logging.getLogger("icrcage.test_progress")
    p = Progress(log, "cage: banana", 1000, "grasps", every_s=10.0, clock=clock)
    with caplog.at_level(logging.INFO, logger="icrcage.test_progress"):
        logged = []
        for done in range(1, 1001):
            clock.t += 0.125  # 8 grasps/s: 125 s in all (exact in binary)
            logged.append(p.update(done))
    lines = [r.getMessage() for r in caplog.records]
    # one line per 10 s (the first after 10 s), and the last iteration's
    assert sum(logged) == len(lines) == 13  # 80, 160, ..., 960 and 1000
    assert lines[0] == "cage: banana: 80/1000 grasps (8%) in 10 s, 8 grasps/s, ETA 1 min 55 s"
    assert lines[-1] == "cage: banana: 1000/1000 grasps (100%) in 2 min 05 s, 8 grasps/s"


def test_every_update_when_the_interval_is_zero(caplog):
    clock = Clock()
    p = Progress(logging.getLogger("icrcage.test_progress"), "learn cv", 3, "folds",
                 every_s=0, clock=clock)
    with caplog.at_level(logging.INFO, logger="icrcage.test_progress"):
        for done in (1, 2, 3):
            clock.t += 30
            assert p.update(done)
    assert caplog.records[0].getMessage() == "learn cv: 1/3 folds (33%) in 30 s, 0.0333 folds/s, ETA 1 min 00 s"


@pytest.mark.parametrize("total", [0, 5])
def test_no_time_elapsed_is_no_division_by_zero(total):
    p = Progress(logging.getLogger("x"), "x", total, clock=Clock())
    assert p.line(0).startswith("x: 0/")
