"""``network.commands.mode``: the command radio carries the event-triggered packets (``"event"``, the
default) or streams every loop's latest command every control period (``"stream"``).

Metamorphic relations on short runs of the paper's controller (AETM) over the radio: without loss or
latency the actuator holds the same command either way (the trajectories agree bit for bit) while the
stream sends one packet per loop and call; under Bernoulli loss p the stream delivers 1 - p of its
packets (binomial bounds) and the trajectories part.
"""

from __future__ import annotations

import numpy as np
import pytest

import quavmj
from quavmj.config.schema import ConfigError

RADIO = {"duration": 1.0, "network.enabled": True, "network.command_link": "radio", "controller.trigger": "aetm"}


def _run(**over):
    run = quavmj.run(quavmj.load_scenario("paper", {**RADIO, **over}))
    assert run.status == "ok", run.message
    return run


def _loops(run):
    return [(a, loop, ev) for a in run.summary["agents"] for loop, ev in a["events"].items()]


def test_a_bad_mode_is_one_error_naming_the_key():
    with pytest.raises(ConfigError, match=r"network\.commands\.mode"):
        quavmj.load_scenario("paper", {"network.commands.mode": "burst"})
    with pytest.raises(ConfigError, match="mode"):  # the neighbour channel broadcasts at its rate: no mode
        quavmj.load_scenario("paper", {"network.neighbours.mode": "stream"})


def test_without_loss_streaming_changes_the_packets_not_the_flight():
    event, stream = _run(), _run(**{"network.commands.mode": "stream"})
    assert np.array_equal(event.series["pos"], stream.series["pos"])
    assert np.array_equal(event.series["rx_torque"], stream.series["rx_torque"])
    for (_, _, ev), (_, _, st) in zip(_loops(event), _loops(stream)):
        assert ev["delivered"] == ev["transmissions"] < ev["control_calls"]  # AETM skips calls
        assert st["delivered"] == st["control_calls"] and st["transmissions"] == ev["transmissions"]


def test_under_loss_the_stream_delivers_one_minus_p_and_flies_otherwise():
    p = 0.3
    loss = {"network.commands.loss.kind": "bernoulli", "network.commands.loss.p": p}
    event, stream = _run(**loss), _run(**loss, **{"network.commands.mode": "stream"})
    sent = sum(ev["control_calls"] for _, _, ev in _loops(stream))
    got = sum(ev["delivered"] for _, _, ev in _loops(stream))
    assert sum(ev["delivered"] + ev["dropped"] for _, _, ev in _loops(stream)) == sent
    sd = np.sqrt(p * (1 - p) / sent)
    assert abs(got / sent - (1 - p)) < 4 * sd, (got, sent)
    assert not np.array_equal(event.series["pos"], stream.series["pos"])
