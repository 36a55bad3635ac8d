"""Commands queued together (a SIGHUP reload's: rigd.service.reload) are queued all or none and
applied at one tick, which the tick's wall-time share of commands never splits; a command
queued alone after them waits for the next tick as before."""

import pytest

from rigd import build
from rigd.api.commands import MAX_QUEUE, Busy
from rigd.config import load


@pytest.fixture
def controls(make_loop):
    cfg = load(None, ["loop.clock=wall", "rig.duration_s=10", "log.enabled=false"])
    return build.controls(cfg, make_loop(cfg).parts, [], service=True)


def test_a_tick_whose_share_is_spent_still_applies_the_whole_group(controls):
    c = controls
    c.submit_together([("mark", {"note": "a"}), ("mark", {"note": "b"})], None, "SIGHUP")
    c.submit("mark", {"note": "c"}, "client")
    c._budget_ns = 1  # the share spent by the first command
    c.apply(1.0)
    assert c.applied == 2 and [p.params.note for p in c.inbox] == ["c"]
    c.apply(1.01)
    assert c.applied == 3 and not c.inbox


def test_a_group_that_does_not_fit_is_queued_not_at_all(controls):
    c = controls
    for i in range(MAX_QUEUE - 1):
        c.submit("mark", {"note": f"m{i}"}, "client")
    with pytest.raises(Busy, match="not room for 2 more"):
        c.submit_together([("mark", {"note": "a"}), ("mark", {"note": "b"})], None, "SIGHUP")
    assert len(c.inbox) == MAX_QUEUE - 1 and not any(p.joined for p in c.inbox)
    with pytest.raises(Busy, match=f"{MAX_QUEUE} commands already wait for the loop"):
        c.submit("mark", {"note": "x"}, "client")
        c.submit("mark", {"note": "y"}, "client")
