"""The link's engaged state: commands only while armed in the engaged mode, then released."""

import pytest

from bridge.mavlink.engagement import DISENGAGED, NOT_ENGAGED, Engagement


def engaged(mode="GUIDED"):
    e = Engagement()
    e.begin()
    e.chose(mode)
    assert e.finish(mode, armed=True) is None
    return e


def test_nothing_before_engage():
    e = Engagement()
    assert not e.active and e.release_reason == NOT_ENGAGED and not e.commands("GUIDED")
    assert e.observe("GUIDED", armed=True) is None and not e.active


def test_engaging_keeps_the_keepalive_on_and_ignores_the_old_mode():
    e = Engagement()
    e.begin()
    assert e.active and not e.commands("MANUAL")  # keepalive yes, commands not yet
    assert e.observe("MANUAL", armed=False) is None and e.active  # still switching
    e.chose("ALT_HOLD")
    assert e.commands("ALT_HOLD") and not e.commands("MANUAL")
    assert e.observe("ALT_HOLD", armed=False) is None  # zero command before arming
    assert e.finish("ALT_HOLD", armed=True) is None and e.active


@pytest.mark.parametrize(
    ("mode", "armed", "why"),
    [
        ("MANUAL", True, "vehicle in MANUAL (engaged GUIDED)"),
        ("ALT_HOLD", True, "vehicle in ALT_HOLD (engaged GUIDED)"),
        ("SURFACE", True, "vehicle in SURFACE (engaged GUIDED)"),
        ("GUIDED", False, "vehicle disarmed (engaged GUIDED)"),
        ("MANUAL", False, "vehicle disarmed (engaged GUIDED)"),
    ],
)
def test_telemetry_releases_and_it_stays_released(mode, armed, why):
    e = engaged("GUIDED")
    assert e.observe("GUIDED", armed=True) is None and e.commands("GUIDED")
    assert e.observe(mode, armed) == why
    assert not e.active and e.release_reason == why
    assert e.observe("GUIDED", armed=True) is None  # back in GUIDED: still released
    assert not e.commands("GUIDED") and e.mode == "GUIDED"
    e.begin()  # only a new engage takes it back
    e.chose("GUIDED")
    assert e.finish("GUIDED", armed=True) is None and e.commands("GUIDED")


def test_finish_releases_when_the_vehicle_already_left():
    e = Engagement()
    e.begin()
    e.chose("GUIDED")
    assert e.finish("MANUAL", armed=True) == "vehicle in MANUAL (engaged GUIDED)"
    assert not e.active


def test_disengage_and_failed_engage():
    e = engaged("ALT_HOLD")
    assert e.release(DISENGAGED) and e.release_reason == DISENGAGED and not e.active
    assert not e.release("again")  # the first reason is kept
    e.begin()
    assert e.release("engage failed: no ACK") and not e.engaging
    assert e.release_reason == "engage failed: no ACK" and e.mode is None
