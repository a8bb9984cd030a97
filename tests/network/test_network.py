"""[network]: ideal links change no bit; latency, loss, bursts, range, path loss, jitter and capacity
do what their parameters say (the link kernels over >= 10,000 packets, and whole runs); a cut link
leaves the receiving controller on the stale value; the same seed gives the same packets on the
local pool and on Ray."""

from __future__ import annotations

import json

import numba
import numpy as np
import pytest

import quavmj
from quavmj.config.tables.sensing import LinkSpec, LossSpec, RangeSpec
from quavmj.network.links import (
    LOST,
    OUT_OF_RANGE,
    STAT_FIELDS,
    attempt,
    deliver,
    enqueue,
    link_model,
    make_links,
    packet_error_rate,
)
from quavmj.physics.random_streams import stream_keys

H = 1e-3
STALE = STAT_FIELDS.index("stale")


@numba.njit(cache=True)  # compiled once per cache, not in every test process (~5 s)
def _stream(m, L, steps, d):
    """One link, a packet sent every step at distance d: (delay or LOST/OUT_OF_RANGE, send step
    of what the receiver holds after each step)."""
    outcome = np.empty(steps, np.int64)
    held = np.empty(steps, np.int64)
    for k in range(steps):
        delay = attempt(m, L, 0, d)
        outcome[k] = delay
        if delay >= 0:
            enqueue(L, 0, k, delay)
        deliver(L, 0, k)
        held[k] = L.held[0]
    return outcome, held


def _link(spec: LinkSpec, seed: int = 0):
    m = link_model(spec, H)
    return m, make_links(m, stream_keys(seed, 99, 1), 1, 1)


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_fixed_latency_delays_every_received_value_by_exactly_d_steps():
    for d in (0, 1, 5, 37):
        m, L = _link(LinkSpec(latency=d * H))
        outcome, held = _stream(m, L, 2000, 0.0)
        assert np.all(outcome == d)
        k = np.arange(2000)
        assert np.array_equal(held, np.where(k >= d, k - d, -1))


@pytest.mark.parametrize("p", [0.05, 0.2, 0.5])
def test_bernoulli_loss_rate_within_4_sigma_over_20000_packets(p):
    m, L = _link(LinkSpec(loss=LossSpec(kind="bernoulli", p=p)))
    outcome, _ = _stream(m, L, 20_000, 0.0)
    lost = np.mean(outcome == LOST)
    assert abs(lost - p) < 4 * np.sqrt(p * (1 - p) / 20_000)


def _bursts(lost: np.ndarray) -> np.ndarray:
    edges = np.diff(np.concatenate([[0], lost.astype(int), [0]]))
    return np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)


@pytest.mark.parametrize("p_gb, p_bg", [(0.05, 0.25), (0.01, 0.5)])
def test_gilbert_elliott_mean_burst_length_and_loss_rate_match(p_gb, p_bg):
    m, L = _link(LinkSpec(loss=LossSpec(kind="gilbert_elliott", p_gb=p_gb, p_bg=p_bg)))
    outcome, _ = _stream(m, L, 200_000, 0.0)
    bursts = _bursts(outcome == LOST)
    mean, se = bursts.mean(), bursts.std() / np.sqrt(bursts.size)
    assert abs(mean - 1 / p_bg) < 4 * se, (mean, 1 / p_bg)
    pi_bad = p_gb / (p_gb + p_bg)
    assert abs(np.mean(outcome == LOST) - pi_bad) < 0.1 * pi_bad


def test_a_link_beyond_range_delivers_nothing():
    for kind in ("disk", "pathloss"):
        m, L = _link(LinkSpec(range=RangeSpec(kind=kind, max_range=10.0)))
        outcome, held = _stream(m, L, 10_000, 10.5)
        assert np.all(outcome == OUT_OF_RANGE) and np.all(held == -1)
        outcome, _ = _stream(*_link(LinkSpec(range=RangeSpec(kind="disk", max_range=10.0))), 1000, 9.5)
        assert np.all(outcome == 0)


def test_path_loss_packet_error_rate_grows_with_distance():
    spec = LinkSpec(range=RangeSpec(kind="pathloss", max_range=1e4, noise_floor=-60.0, sigma_db=6.0))
    m = link_model(spec, H)
    d = np.array([20.0, 25.0, 30.0, 35.0, 40.0, 50.0])  # without shadowing: the edge at 20-50 m
    per = np.array([packet_error_rate(m, x, 0.0) for x in d])
    assert np.all(np.diff(per) > 0) and per[0] < 1e-9 and per[-1] > 0.99
    measured = []
    for x in (5.0, 10.0, 20.0, 40.0, 80.0):  # with log-normal shadowing, 10,000 packets at each distance
        outcome, _ = _stream(*_link(spec, seed=3), 10_000, x)
        measured.append(np.mean(outcome == LOST))
    assert np.all(np.diff(measured) > 0), measured
    assert 0.02 < measured[2] < 0.5  # shadowing spreads the edge: loss well inside it


def test_jitter_is_never_negative_and_a_late_older_packet_is_stale():
    m, L = _link(LinkSpec(latency=3 * H, jitter=4 * H, jitter_dist="exponential"))
    outcome, held = _stream(m, L, 20_000, 0.0)
    assert outcome.min() >= 3
    # mean of round(3 + Exp(4)) steps: within 4 standard errors of 3 + 4 (rounding is unbiased to 0.5 %)
    assert abs(outcome.mean() - 7.0) < 4 * outcome.std() / np.sqrt(outcome.size) + 0.05
    assert np.all(np.diff(held) >= 0)  # what the receiver uses is always in send order
    assert L.stats[0, STALE] > 0  # packets overtook each other
    for dist in ("uniform", "halfnormal"):
        out, _ = _stream(*_link(LinkSpec(latency=2 * H, jitter=5 * H, jitter_dist=dist)), 5000, 0.0)
        assert out.min() >= 2 and out.max() <= (7 if dist == "uniform" else 52) and out.std() > 0.5


# ---------------------------------------------------------------------------------------------
# Whole runs


@pytest.fixture(scope="module")
def base():
    return quavmj.run("paper", overrides={"duration": 1.0})


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_ideal_sensors_and_network_are_the_paper_run_bit_for_bit(base):
    r = quavmj.run("paper", overrides={"duration": 1.0, "sensors.enabled": True, "network.enabled": True,
                                       "network.command_link": "radio"})
    assert [k for k in base.series if not np.array_equal(base.series[k], r.series[k])] == []
    s = r.series
    assert np.array_equal(s["rx_thrust"], s["thrust"]) and np.array_equal(s["rx_torque"], s["torque"])
    assert np.all(s["link_age"] == 0) and np.all(s["link_live"]) and np.all(s["tree_ok"])


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_a_controller_flown_over_a_network_is_the_exact_consensus_again_in_the_next_run(base):
    from quavmj.config.scenario import load_scenario
    from quavmj.simulation.compose import build_controller

    ctrl = build_controller(load_scenario("paper"))
    quavmj.run("paper", overrides={"duration": 0.2, "network.enabled": True, "network.neighbours.latency": 5 * H},
               controller=ctrl)
    assert ctrl.neighbour_channel.on[0] == 1
    r = quavmj.run("paper", overrides={"duration": 1.0}, controller=ctrl)
    assert ctrl.neighbour_channel.on[0] == 0
    assert [k for k in base.series if not np.array_equal(base.series[k], r.series[k])] == []


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_fixed_latency_in_a_run_delays_commands_and_neighbour_states_by_d_steps():
    d = 6
    r = quavmj.run("paper", overrides={"duration": 0.5, "controller.trigger": "time", "network.enabled": True,
                                       "network.neighbours.latency": d * H, "network.command_link": "radio",
                                       "network.commands.latency": d * H, "output.log_every": 1})
    s = r.series
    assert np.array_equal(s["rx_thrust"][d:], s["thrust"][:-d])
    assert np.array_equal(s["rx_torque"][d:], s["torque"][:-d])
    assert np.all(s["rx_torque"][:d] == 0)  # hover thrust and no torque before the first packet
    assert np.allclose(s["link_age"][d:], d * H, rtol=0, atol=1e-15)
    ev = r.summary["agents"][1]["events"]["att"]
    assert ev["latency_mean_s"] == pytest.approx(d * H) and ev["latency_max_s"] == pytest.approx(d * H)
    assert ev["delivered"] == ev["transmissions"] - d  # the last d packets are still in flight


@pytest.mark.compile_group("baselines-then-network-loop", 3)
def test_capacity_per_sender_and_shared_drops_the_excess():
    r = quavmj.run("paper", overrides={"duration": 1.0, "network.enabled": True, "network.neighbours.capacity": 100.0})
    for link in r.summary["network"]["neighbour_links"]:
        assert link["sent"] == 1000 and link["dropped_capacity"] == 900 and link["delivered"] == 100
    r = quavmj.run("paper", overrides={"duration": 1.0, "network.enabled": True, "network.neighbours.capacity": 100.0,
                                       "network.neighbours.capacity_shared": True})
    # 100 broadcasts/s for the whole channel, served in agent order: agent 0 (two links) takes them all
    by_sender = {}
    for link in r.summary["network"]["neighbour_links"]:
        by_sender.setdefault(link["from"], []).append(link["sent"] - link["dropped_capacity"])
    assert sum(v[0] for v in by_sender.values()) == 100


@pytest.mark.compile_group("baselines-then-network-loop", 4)
def test_out_of_range_links_leave_the_graph_and_the_lost_spanning_tree_is_reported():
    # paper offsets: 1 <- 0 is 2.83 m and 3 <- 2 5.66 m apart, 2 <- 0 and 3 <- 1 1.41 m
    r = quavmj.run("paper", overrides={"duration": 0.3, "network.enabled": True,
                                       "network.neighbours.range.kind": "disk", "network.neighbours.range.max_range": 2.0})
    net = r.summary["network"]
    links = {(x["to"], x["from"]): x for x in net["neighbour_links"]}
    assert links[(1, 0)]["delivered"] == 0 and links[(1, 0)]["out_of_range"] == links[(1, 0)]["sent"] == 300
    assert links[(3, 2)]["delivered"] == 0
    assert links[(2, 0)]["delivered"] == 300 and links[(3, 1)]["delivered"] == 300
    tree = net["spanning_tree"]
    assert tree["first_lost_s"] == 0.0 and tree["episodes"] == 1 and tree["lost_s"] == pytest.approx(0.3)
    assert tree["longest_loss_s"] == pytest.approx(0.3) and not tree["held_at_end"]
    assert not r.series["tree_ok"].any()
    live = r.series["link_live"]
    assert not live[:, list(links).index((1, 0))].any()


@pytest.mark.compile_group("baselines-then-network-loop", 5)
def test_a_cut_link_leaves_the_receiving_controller_on_the_stale_value():
    from quavmj.config.scenario import load_scenario
    from quavmj.controllers.formation import formation_step
    from quavmj.controllers.signals import SIGNAL_LAYOUT
    from quavmj.simulation import controller_binding as binding
    from quavmj.simulation.prepared import prepare

    r = prepare(load_scenario("paper", {"duration": 0.01, "network.enabled": True}), None, None)
    ctrl = r.controller
    P, S0 = ctrl.kernel_args
    ch = ctrl.neighbour_channel
    obs = binding.observation(r.w, 0)
    edge = int(np.flatnonzero(ch.indices == 0)[0])  # the first in-edge from agent 0: agent 1 <- 0
    receiver = int(np.searchsorted(ch.indptr, edge, side="right") - 1)

    def e1(stale_shift, on=1):
        S = S0.copy()
        S.nb_pos[:] = obs.pos[ch.indices]
        S.nb_vel[:] = obs.vel[ch.indices]
        S.nb_pos[edge, 0] += stale_shift  # what 1 last received of 0: 0.3 m off the present position
        S.nb_on[0] = on
        sig = np.zeros_like(ctrl.signals)
        formation_step(0, 0.0, obs.pos, obs.vel, obs.quat, obs.R, obs.euler, obs.omega, obs.leader_pos, obs.leader_vel,
                       obs.leader_acc, np.zeros(4), np.zeros((4, 3)), sig, np.zeros((4, 2)), P, S)
        return sig[:, SIGNAL_LAYOUT["e1"]]

    exact, fresh, stale = e1(0.0, on=0), e1(0.0), e1(0.3)
    assert np.array_equal(fresh, exact)  # fresh received values: the consensus of the exact state
    delta = stale - fresh
    weight = P.graph.weights[edge]
    assert delta[receiver, 0] == pytest.approx(-weight * 0.3, abs=1e-12)  # (34) with the stale p_j
    delta[receiver, 0] = 0.0
    assert np.all(delta == 0)  # no other agent or axis sees it


@pytest.mark.slow
def test_the_same_seed_gives_the_same_packets_on_the_local_pool_and_on_ray(tmp_path):
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'quavmj[ray]')")
    from quavmj.config.scenario import load_scenario, scenario_table
    from quavmj.processes.backends import LocalBackend, RayBackend
    from quavmj.studies.sweep.metrics import flatten_summary

    sc = load_scenario("paper", {"duration": 0.5, "seed": 7, "network.enabled": True, "network.command_link": "radio",
                                 "network.neighbours.loss.kind": "bernoulli", "network.neighbours.loss.p": 0.2,
                                 "network.neighbours.jitter": 0.003, "network.neighbours.jitter_dist": "exponential",
                                 "network.commands.loss.kind": "gilbert_elliott", "network.commands.loss.p_gb": 0.05,
                                 "network.commands.loss.p_bg": 0.3})
    table = scenario_table(sc)
    got = {}
    for name, backend in (("local", LocalBackend(1)), ("ray", None)):
        if backend is None:
            ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
            backend = RayBackend(1)
        try:
            (row,) = list(backend.run([(table, name, str(tmp_path / name), flatten_summary)]))
        finally:
            backend.close()
            if name == "ray":
                ray.shutdown()
        assert row["status"] == "ok", row
        summary = json.loads((tmp_path / name / "summary.json").read_text())
        with np.load(tmp_path / name / "timeseries.npz") as series:
            got[name] = (summary["network"], [a["events"] for a in summary["agents"]],
                         {k: series[k] for k in ("delivered_p", "delivered_att", "link_age", "pos")})
    (net_l, ev_l, arr_l), (net_r, ev_r, arr_r) = got["local"], got["ray"]
    assert net_l == net_r and ev_l == ev_r
    assert all(np.array_equal(arr_l[k], arr_r[k]) for k in arr_l)
    assert sum(x["lost"] for x in net_l["neighbour_links"]) > 0


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_a_controller_without_loops_or_neighbour_channel_flies_over_the_network():
    """A user's Python controller: no neighbour channel (it reads the exact observation), no loops
    (it sends the whole command at every call); with a 3-step command latency the airframe applies
    the command of 3 steps before, and the sensors' measurements are what it was given."""
    from conftest import HoverPD

    from quavmj.config.scenario import PAPER_OFFSETS

    ov = {"duration": 0.3, "network.enabled": True, "network.command_link": "radio", "network.commands.latency": 3 * H,
          "sensors.enabled": True, "sensors.mocap.sigma_pos": 1e-4, "output.log_every": 1}
    r = quavmj.run("hover", overrides=ov, controller=HoverPD(4, [list(o) for o in PAPER_OFFSETS]))
    assert r.ok and r.summary["loop"] == "python"
    s = r.series
    assert r.summary["network"]["neighbour_channel"] == "absent" and r.summary["network"]["neighbour_links"] == []
    assert np.array_equal(s["rx_thrust"][3:], s["thrust"][:-3])
    assert s["delivered_command"][3:].all() and not s["delivered_command"][:3].any()
    ev = r.summary["agents"][0]["events"]["command"]
    assert ev["delivered"] == 297 and ev["latency_max_s"] == pytest.approx(3 * H)
    assert not np.array_equal(s["meas_pos"], s["pos"])


def test_path_loss_shortcut_gives_the_full_formulas_values():
    """Below ``pl_clear`` the packet error rate is returned as 0 without evaluating the formula: the
    formula itself must give exactly 0 there, and above it the kernel is the formula."""
    import math

    def full(m, d, shadow):  # the formula as written before the shortcut (RFComms)
        pl = m.l0 + 10.0 * m.exponent * math.log10(max(d, 1e-3)) + shadow
        p_rx = 1e-3 * 10.0 ** ((m.tx_power - pl) / 10.0)
        ber = math.erfc(math.sqrt(p_rx / (1e-3 * 10.0 ** (m.noise_floor / 10.0))))
        return 1.0 if ber >= 1.0 else 1.0 - math.exp(m.bits * math.log1p(-ber))

    for noise in (-90.0, -60.0):
        m = link_model(LinkSpec(range=RangeSpec(kind="pathloss", max_range=1e4, noise_floor=noise)), H)
        assert m.l0 < m.pl_clear < m.tx_power - noise  # formation distances are in the shortcut
        rng = np.random.default_rng(4)
        d = np.r_[np.geomspace(0.1, 2000.0, 400), 10.0 ** ((m.pl_clear - m.l0 + rng.normal(0, 0.5, 200)) / 25.0)]
        for x, shadow in zip(d, rng.normal(0.0, 10.0, d.size)):
            assert packet_error_rate(m, x, shadow) == full(m, x, shadow)
        assert packet_error_rate.py_func(m, 1.0, 0.0) == 0.0 and full(m, 1.0, 0.0) == 0.0
