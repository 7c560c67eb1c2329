"""bridge.timing's freeze_collector / release_collector nest: a master's release undoes its own freeze
only, neither another master's still running nor the freeze of the CLI's imports before them."""

import gc

import pytest

from bridge import timing


@pytest.fixture
def unfrozen(monkeypatch):
    gc.unfreeze()
    monkeypatch.setattr(timing, "_freezes", 0, raising=False)
    monkeypatch.setattr(timing, "_frozen_before", 0, raising=False)
    yield
    gc.unfreeze()


def test_the_last_release_unfreezes_and_not_before(unfrozen):
    timing.freeze_collector(collect=False)  # two masters in one process, one per bus
    timing.freeze_collector(collect=False)
    timing.release_collector()  # the first stops: the other runs on, frozen
    assert gc.get_freeze_count() > 0
    timing.release_collector()
    assert gc.get_freeze_count() == 0
    timing.release_collector()  # a stop without a start
    timing.freeze_collector(collect=False)
    assert gc.get_freeze_count() > 0


def test_what_the_process_froze_before_stays_frozen(unfrozen):
    kept = [object() for _ in range(1000)]
    gc.freeze()  # as the CLI freezes its imports
    before = gc.get_freeze_count()
    timing.freeze_collector(collect=False)
    timing.release_collector()
    assert gc.get_freeze_count() >= before
    assert kept
