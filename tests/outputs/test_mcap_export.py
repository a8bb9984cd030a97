"""The MCAP export (quavmj.outputs.mcap) read back by other implementations and compared with the log.

Readers: ``rosbags`` (its own MCAP reader and its own CDR deserialiser, with ROS 2 Humble's message
definitions from its type store, not the file's) and ``mcap`` (its reader with CRC validation, and
``mcap_ros2``'s decoder, which decodes from the schema texts the file carries).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import quavmj

pytest.importorskip("mcap", reason="the mcap extra (pip install quavmj[mcap] or [test])")
pytest.importorskip("mcap_ros2", reason="the mcap extra (pip install quavmj[mcap] or [test])")
rosbags_hl = pytest.importorskip("rosbags.highlevel", reason="rosbags, in the test extra")
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from scipy.spatial.transform import Rotation

from quavmj.outputs.mcap import cdr, schemas
from quavmj.outputs.mcap.export import MCAP_NAME, ExportError, export_run_dir
from quavmj.outputs.mcap.source import ArraySource
from quavmj.outputs.mcap.topics import RunInfo, UnknownProfile, profile
from quavmj.outputs.mcap.writer import write_mcap

TS = get_typestore(Stores.ROS2_HUMBLE)
GROUPS = {"position": ("p1", "pos"), "velocity": ("p2", "vel"), "attitude": ("att1", "euler"), "rate": ("att2", "omega")}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("mcap") / "run"
    res = quavmj.run("paper", overrides={"duration": 1.0, "output.mcap": True}, out_dir=out)
    assert res.ok
    return out


def _read(path: Path) -> dict[str, list]:
    """topic -> [(log time ns, message, msgtype)], every message, by rosbags with its own definitions."""
    out: dict[str, list] = {}
    with rosbags_hl.AnyReader([path], default_typestore=TS) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, TS.deserialize_cdr(raw, conn.msgtype), conn.msgtype))
    return out


def _stamp(msg) -> int:
    return msg.sec * 1_000_000_000 + msg.nanosec


def _xyz(v) -> list[float]:
    return [v.x, v.y, v.z]


def _xyzw(q) -> list[float]:
    return [q.x, q.y, q.z, q.w]


def test_every_message_matches_the_log(run_dir):
    z = np.load(run_dir / "timeseries.npz")
    import json

    summary = json.loads((run_dir / "summary.json").read_text())
    msgs = _read(run_dir / MCAP_NAME)
    n, rows = z["pos"].shape[1], len(z["t"])
    t_ns = np.rint(z["t"] * 1e9).astype(np.int64)
    xyzw = z["quat"][..., [1, 2, 3, 0]]

    def stamped(topic, typ, frame):
        got = msgs[topic]
        assert [m[2] for m in got] == [typ] * rows
        assert [m[0] for m in got] == list(t_ns)  # every logged row, at its simulated time
        assert [_stamp(m[1].header.stamp) for m in got] == list(t_ns)
        assert {m[1].header.frame_id for m in got} == {frame}
        return [m[1] for m in got]

    for i in range(n):
        a = f"cf{i + 1}"
        pose = stamped(f"/{a}/pose", "geometry_msgs/msg/PoseStamped", "world")
        np.testing.assert_array_equal([_xyz(m.pose.position) for m in pose], z["pos"][:, i])  # exactly
        np.testing.assert_array_equal([_xyzw(m.pose.orientation) for m in pose], xyzw[:, i])
        odom = stamped(f"/{a}/odom", "nav_msgs/msg/Odometry", "world")
        assert {m.child_frame_id for m in odom} == {a}
        np.testing.assert_array_equal([_xyz(m.pose.pose.position) for m in odom], z["pos"][:, i])
        body = Rotation.from_quat(xyzw[:, i]).inv().apply(z["vel"][:, i])  # REP 105: twist in the child frame
        np.testing.assert_allclose([_xyz(m.twist.twist.linear) for m in odom], body, rtol=0, atol=1e-12)
        np.testing.assert_array_equal([_xyz(m.twist.twist.angular) for m in odom], z["omega"][:, i])
        assert all(not m.pose.covariance.any() and not m.twist.covariance.any() for m in odom)
        wrench = stamped(f"/{a}/wrench", "geometry_msgs/msg/WrenchStamped", a)
        np.testing.assert_array_equal([_xyz(m.wrench.force) for m in wrench],
                                      np.c_[np.zeros((rows, 2)), z["thrust"][:, i]])
        np.testing.assert_array_equal([_xyz(m.wrench.torque) for m in wrench], z["torque"][:, i])
        ref = stamped(f"/{a}/reference", "geometry_msgs/msg/PointStamped", "world")
        np.testing.assert_array_equal([_xyz(m.point) for m in ref], z["ref_pos"][:, i])
        for label, (g, state) in GROUPS.items():
            mar = stamped(f"/{a}/margin/{label}", "geometry_msgs/msg/Vector3Stamped", a)
            x = z[state][:, i]
            expect = np.minimum(z[f"hi_{g}"][:, i] - x, x - z[f"lo_{g}"][:, i])
            np.testing.assert_array_equal([_xyz(m.vector) for m in mar], expect)
        for loop in ("p", "att"):
            got = msgs[f"/{a}/transmit/{loop}"]
            steps = np.flatnonzero(z[f"transmit_{loop}"][:, i])
            assert [m[0] for m in got] == list(steps * 1_000_000)  # h = 1 ms: each at its own instant
            assert [m[1].data for m in got] == list(range(1, len(steps) + 1))
            assert len(got) == summary["agents"][i][f"triggers_{loop}"]  # the runner's own count
    tf = msgs["/tf"]
    assert [m[0] for m in tf] == list(t_ns)
    for row, (_, m, _) in enumerate(tf):
        assert [x.child_frame_id for x in m.transforms] == [f"cf{i + 1}" for i in range(n)]
        assert {x.header.frame_id for x in m.transforms} == {"world"}
        assert {_stamp(x.header.stamp) for x in m.transforms} == {t_ns[row]}
        np.testing.assert_array_equal([_xyz(x.transform.translation) for x in m.transforms], z["pos"][row])
        np.testing.assert_array_equal([_xyzw(x.transform.rotation) for x in m.transforms], xyzw[row])
    leader = stamped("/leader/reference", "geometry_msgs/msg/PointStamped", "world")
    np.testing.assert_array_equal([_xyz(m.point) for m in leader], z["leader"])
    lv = stamped("/leader/velocity", "geometry_msgs/msg/Vector3Stamped", "world")
    np.testing.assert_array_equal([_xyz(m.vector) for m in lv], z["leader_vel"])
    clock = msgs["/clock"]  # the paper's controller runs at every physics step
    steps = summary["steps"]
    assert [m[0] for m in clock] == [k * 1_000_000 for k in range(steps)]
    assert [_stamp(m[1].clock) for m in clock] == [k * 1_000_000 for k in range(steps)]
    assert "/cf1/rotors" not in msgs  # the ideal airframe has no rotors


def test_mcap_reader_validates_and_decodes_as_rosbags_does(run_dir):
    from mcap.reader import make_reader
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory

    path = run_dir / MCAP_NAME
    with open(path, "rb") as fh:  # every record, every chunk's CRC checked
        records = list(StreamReader(fh, validate_crcs=True).records)
    assert records
    _check_message_indexes(path)
    theirs = _read(path)
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        seen: dict[str, list] = {}
        last = -1
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            assert message.log_time >= last
            last = message.log_time
            seen.setdefault(channel.topic, []).append(decoded)
    counts = {summary.channels[c].topic: k for c, k in summary.statistics.channel_message_counts.items()}
    assert counts == {topic: len(v) for topic, v in seen.items()} == {topic: len(v) for topic, v in theirs.items()}
    assert summary.statistics.message_count == sum(counts.values())
    # mcap_ros2 decodes with the file's schema texts, rosbags with its own definitions: the same values
    for topic in ("/cf2/odom", "/tf", "/cf3/margin/rate", "/cf1/transmit/att", "/clock"):
        for mine, ref in zip(seen[topic][::7], theirs[topic][::7]):
            assert _flat(mine) == _flat(ref[1])


def _check_message_indexes(path: Path) -> None:
    """Every Message Index entry points at a Message record of its channel with its log time, and
    the indexes of a chunk cover each of its messages once."""
    import zstandard
    from mcap.records import Chunk, MessageIndex
    from mcap.stream_reader import StreamReader

    chunk, covered, total = None, 0, 0
    with open(path, "rb") as fh:
        for rec in StreamReader(fh, emit_chunks=True).records:
            if isinstance(rec, Chunk):
                assert chunk is None or covered == total  # the previous chunk's messages were all indexed
                chunk = zstandard.ZstdDecompressor().decompress(rec.data, max_output_size=rec.uncompressed_size)
                covered, total, at = 0, 0, 0
                while at < len(chunk):
                    total += chunk[at] == 0x05
                    at += 9 + int.from_bytes(chunk[at + 1:at + 9], "little")
            elif isinstance(rec, MessageIndex):
                for t, off in rec.records:
                    assert chunk[off] == 0x05
                    assert int.from_bytes(chunk[off + 9:off + 11], "little") == rec.channel_id
                    assert int.from_bytes(chunk[off + 15:off + 23], "little") == t
                covered += len(rec.records)
    assert chunk is not None and covered == total


def _flat(msg) -> list:
    """The field values of a decoded message, depth first (either decoder's objects)."""
    if isinstance(msg, (int, float, str)):
        return [msg]
    if isinstance(msg, (list, tuple)):
        return [x for m in msg for x in _flat(m)]
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    names = getattr(msg, "__slots__", None) or [k for k in vars(msg) if not k.startswith("_")]
    return [x for k in names if not k.startswith("_") for x in _flat(getattr(msg, k))]


def test_export_of_the_run_directory_is_the_file_the_run_wrote(run_dir, tmp_path):
    """Streamed from timeseries.npz or written from the run's arrays in memory: the same bytes."""
    from quavmj.config.scenario import load_scenario
    from quavmj.simulation.controller_binding import scenario_control_every

    out = tmp_path / "again.mcap"
    counts = export_run_dir(run_dir, out, control_every=scenario_control_every(load_scenario(run_dir / "scenario.toml")))
    assert out.read_bytes() == (run_dir / MCAP_NAME).read_bytes()
    assert counts["/cf1/pose"] == 100


def test_px4_profile_renames_namespaces_and_frames(run_dir, tmp_path):
    out = tmp_path / "px4.mcap"
    export_run_dir(run_dir, out, "px4", control_every=1)
    msgs = _read(out)
    cs = _read(run_dir / MCAP_NAME)
    assert sorted(msgs) == sorted(t.replace("/cf", "/px4_") for t in cs)
    assert msgs["/px4_2/odom"][0][1].child_frame_id == "px4_2"
    assert [x.child_frame_id for x in msgs["/tf"][0][1].transforms] == ["px4_1", "px4_2", "px4_3", "px4_4"]
    for (t0, a, _), (t1, b, _) in zip(msgs["/px4_3/pose"], cs["/cf3/pose"]):
        assert t0 == t1 and _xyz(a.pose.position) == _xyz(b.pose.position)


def test_mcap_is_off_by_default_and_force_leaves_no_stale_file(tmp_path):
    """``output.mcap`` off writes no run.mcap, and a run with --force into a directory that held one
    removes it (a file of the earlier run beside the new results would be read as theirs)."""
    out = tmp_path / "r"
    quavmj.run("paper", overrides={"duration": 0.2, "output.mcap": True}, out_dir=out)
    assert (out / MCAP_NAME).is_file()
    quavmj.run("paper", overrides={"duration": 0.2}, out_dir=out, force=True)
    assert not (out / MCAP_NAME).exists()
    assert quavmj.load_scenario("paper").output.mcap is False


# ---------------------------------------------------------------------------------------------
# Quick tests without a simulation


@pytest.mark.parametrize("name", sorted(schemas.DEFINITIONS))
def test_schema_texts_define_the_fields_rosbags_knows(name):
    """Each schema text, parsed by rosbags, declares the fields of ROS 2 Humble's definition."""
    parsed = get_types_from_msg(schemas.schema_text(name), schemas.schema_name(name))
    full = schemas.schema_name(name)
    mine = [(f, str(d)) for f, d in parsed[full][1]]
    theirs = [(f, str(d)) for f, d in TS.fielddefs[full][1]]
    assert [f for f, _ in mine] == [f for f, _ in theirs]
    assert _kinds(parsed[full][1]) == _kinds(TS.fielddefs[full][1])


def _kinds(fields) -> list:
    return [(name, _kind(desc)) for name, desc in fields]


def _kind(desc):
    node, arg = desc
    if hasattr(node, "name"):  # Nodetype enum
        node = node.name
    if isinstance(arg, tuple) and len(arg) == 2 and not isinstance(arg[0], str):
        inner, count = arg
        return (node, _kind(inner), count)
    if isinstance(arg, tuple):  # (primitive, bound)
        return (node, arg[0])
    return (node, str(arg))


def _one(lay: cdr.Layout, values: dict) -> bytes:
    rec = np.empty((1, lay.size), np.uint8)
    rec[:] = lay.template(7)
    view = rec.view(lay.dtype()).reshape(1)
    for k, v in values.items():
        view[k] = v
    return rec.tobytes()


def test_records_are_the_cdr_rosbags_serialises():
    """Each layout's payload is byte for byte rosbags' CDR of the same message, and the record
    header says MCAP Message, its length, channel and times."""
    T = TS.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    V3, Q, P = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Point"]
    rng = np.random.default_rng(3)
    p, q, v, w = rng.normal(size=3), rng.normal(size=4), rng.normal(size=3), rng.normal(size=3)
    hdr = {"sec": 12, "nanosec": 345_000_000}
    cov = np.zeros(36)

    def h(frame):
        return Header(stamp=Time(sec=12, nanosec=345_000_000), frame_id=frame)

    cases = [
        (cdr.pose_stamped("world"), {**hdr, "position": p, "orientation": q},
         T["geometry_msgs/msg/PoseStamped"](header=h("world"), pose=T["geometry_msgs/msg/Pose"](
             position=P(*p), orientation=Q(*q)))),
        (cdr.odometry("world", "cf12"), {**hdr, "position": p, "orientation": q, "linear": v, "angular": w},
         T["nav_msgs/msg/Odometry"](header=h("world"), child_frame_id="cf12",
                                     pose=T["geometry_msgs/msg/PoseWithCovariance"](
                                         pose=T["geometry_msgs/msg/Pose"](position=P(*p), orientation=Q(*q)), covariance=cov),
                                     twist=T["geometry_msgs/msg/TwistWithCovariance"](
                                         twist=T["geometry_msgs/msg/Twist"](linear=V3(*v), angular=V3(*w)), covariance=cov))),
        (cdr.wrench_stamped("cf1"), {**hdr, "force": v, "torque": w},
         T["geometry_msgs/msg/WrenchStamped"](header=h("cf1"), wrench=T["geometry_msgs/msg/Wrench"](
             force=V3(*v), torque=V3(*w)))),
        (cdr.tf_message("world", ["cf1", "cf10"]),
         {"t0_sec": 12, "t0_nanosec": 345_000_000, "t1_sec": 12, "t1_nanosec": 345_000_000,
          "t0_translation": p, "t0_rotation": q, "t1_translation": v, "t1_rotation": q[::-1]},
         T["tf2_msgs/msg/TFMessage"](transforms=[
             T["geometry_msgs/msg/TransformStamped"](header=h("world"), child_frame_id=c, transform=T[
                 "geometry_msgs/msg/Transform"](translation=V3(*tr), rotation=Q(*rot)))
             for c, tr, rot in (("cf1", p, q), ("cf10", v, q[::-1]))])),
        (cdr.clock(), hdr, T["rosgraph_msgs/msg/Clock"](clock=Time(sec=12, nanosec=345_000_000))),
        (cdr.point_stamped("world"), {**hdr, "point": p}, T["geometry_msgs/msg/PointStamped"](header=h("world"), point=P(*p))),
        (cdr.vector3_stamped("px4_3"), {**hdr, "vector": v},
         T["geometry_msgs/msg/Vector3Stamped"](header=h("px4_3"), vector=V3(*v))),
        (cdr.uint64(), {"data": 2**40 + 5}, T["std_msgs/msg/UInt64"](data=2**40 + 5)),
        (cdr.float64_multi_array("sent,delivered", 5), {"data": rng.normal(size=5)}, None),
    ]
    for lay, values, msg in cases:
        rec = _one(lay, {**values, "log_time": 99, "publish_time": 98})
        assert rec[0] == 0x05 and int.from_bytes(rec[1:9], "little") == len(rec) - 9
        assert int.from_bytes(rec[9:11], "little") == 7
        assert int.from_bytes(rec[15:23], "little") == 99 and int.from_bytes(rec[23:31], "little") == 98
        if msg is None:  # a Float64MultiArray: its values decoded back
            msg = TS.deserialize_cdr(rec[31:], "std_msgs/msg/Float64MultiArray")
            assert msg.layout.dim[0].label == "sent,delivered" and msg.layout.dim[0].size == 5
            np.testing.assert_array_equal(msg.data, values["data"])
            continue
        assert rec[31:] == bytes(TS.serialize_cdr(msg, msg.__msgtype__))


def test_rotor_and_network_topics_from_their_arrays(tmp_path):
    """A synthetic log with rotors, a radio command link and neighbour links: each array reaches
    its topic, at every logged row."""
    rng = np.random.default_rng(0)
    n, rows, every = 3, 7, 4
    steps = rows * every - 2  # a last row short of a whole window
    t = np.arange(rows) * every * 0.002
    arr = {"t": t, "pos": rng.normal(size=(rows, n, 3)), "vel": rng.normal(size=(rows, n, 3)),
           "quat": Rotation.random(rows * n, random_state=1).as_quat()[:, [3, 0, 1, 2]].reshape(rows, n, 4),
           "omega": rng.normal(size=(rows, n, 3)), "thrust": rng.random((rows, n)), "torque": rng.normal(size=(rows, n, 3)),
           "leader": rng.normal(size=(rows, 3)), "leader_vel": rng.normal(size=(rows, 3)),
           "ref_pos": rng.normal(size=(rows, n, 3)), "rotor_thrust": rng.random((rows, n, 4)),
           "delivered_u": rng.random((rows, n)) < 0.5, "dropped_u": np.cumsum(rng.integers(0, 2, (rows, n)), 0).astype(np.int32),
           "transmit_u": rng.random((steps, n)) < 0.3,
           "link_from": np.array([1, 0, 2]), "link_to": np.array([0, 1, 1])}
    e = 3
    for f in ("link_sent", "link_delivered", "link_dropped"):
        arr[f] = np.cumsum(rng.integers(0, 3, (rows, e)), 0)
    arr["link_age"], arr["link_live"] = rng.random((rows, e)), rng.random((rows, e)) < 0.5
    info = RunInfo(n=n, h=0.002, log_every=every, control_every=2, steps=steps, loops=("u",), keys=frozenset(arr),
                   link_from=arr["link_from"], link_to=arr["link_to"])
    out = tmp_path / "syn.mcap"
    with open(out, "wb") as fh:
        write_mcap(fh, ArraySource(arr), info, profile("crazyswarm2"))
    msgs = _read(out)
    assert [m[0] for m in msgs["/clock"]] == [k * 2_000_000 for k in range(0, steps, 2)]
    for i in range(n):
        a = f"cf{i + 1}"
        rot = msgs[f"/{a}/rotors"]
        assert {m[1].layout.dim[0].label for m in rot} == {"rotor_thrust_N"}
        np.testing.assert_array_equal([m[1].data for m in rot], arr["rotor_thrust"][:, i])
        link = msgs[f"/{a}/command_link/u"]
        np.testing.assert_array_equal([m[1].data for m in link], np.c_[arr["delivered_u"][:, i], arr["dropped_u"][:, i]])
        tx = msgs[f"/{a}/transmit/u"]
        assert [m[0] for m in tx] == list(np.flatnonzero(arr["transmit_u"][:, i]) * 2_000_000)
    for k, (j, i) in enumerate(zip(arr["link_from"], arr["link_to"])):
        got = msgs[f"/cf{i + 1}/network/from_cf{j + 1}"]
        expect = np.c_[arr["link_sent"][:, k], arr["link_delivered"][:, k], arr["link_dropped"][:, k],
                       arr["link_age"][:, k], arr["link_live"][:, k]]
        np.testing.assert_array_equal([m[1].data for m in got], expect)
        assert [m[0] for m in got] == [round(x * 1e9) for x in t]


def test_messages_of_many_chunks_stay_in_time_order(tmp_path, monkeypatch):
    """Small chunks: every chunk's messages and the file as a whole in log-time order, and the
    per-topic counts of the summary right (the Message Indexes point at their messages)."""
    from mcap.reader import make_reader

    from quavmj.outputs.mcap import writer

    monkeypatch.setattr(writer, "CHUNK_BYTES", 3000)
    rng = np.random.default_rng(1)
    n, rows, every = 2, 40, 5
    arr = {"pos": rng.normal(size=(rows, n, 3)), "quat": np.tile([1.0, 0, 0, 0], (rows, n, 1)),
           "vel": rng.normal(size=(rows, n, 3)), "omega": rng.normal(size=(rows, n, 3)),
           "thrust": rng.random((rows, n)), "torque": rng.normal(size=(rows, n, 3)), "leader": rng.normal(size=(rows, 3)),
           "leader_vel": rng.normal(size=(rows, 3)), "ref_pos": rng.normal(size=(rows, n, 3)),
           "transmit_a": rng.random((rows * every, n)) < 0.4}
    info = RunInfo(n=n, h=0.001, log_every=every, control_every=1, steps=rows * every, loops=("a",), keys=frozenset(arr))
    out = tmp_path / "c.mcap"
    with open(out, "wb") as fh:
        write_mcap(fh, ArraySource(arr), info, profile("crazyswarm2"))
    with open(out, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        assert len(summary.chunk_indexes) > 5
        by_topic: dict[str, list] = {}
        for _, channel, message in reader.iter_messages(log_time_order=False):  # file order
            by_topic.setdefault(channel.topic, []).append(message.log_time)
        for idx in summary.chunk_indexes:
            assert idx.message_start_time <= idx.message_end_time
    for topic, times in by_topic.items():
        assert times == sorted(times), topic
    _check_message_indexes(out)
    assert by_topic["/clock"] == [k * 1_000_000 for k in range(rows * every)]
    assert len(by_topic["/cf2/transmit/a"]) == int(arr["transmit_a"][:, 1].sum())


# ---------------------------------------------------------------------------------------------
# Bad input: one line each


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "quavmj.cli", *args], check=False, capture_output=True, text=True, timeout=300)


def test_a_directory_without_a_log_is_one_line(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(ExportError, match="has no timeseries.npz"):
        export_run_dir(tmp_path / "empty", tmp_path / "x.mcap", control_every=1)
    p = _cli("export", str(tmp_path / "empty"), "--mcap", str(tmp_path / "x.mcap"))
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "has no timeseries.npz" in p.stderr
    assert not (tmp_path / "x.mcap").exists()
    p = _cli("export", str(tmp_path / "nowhere"), "--mcap", str(tmp_path / "x.mcap"))
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "no such directory" in p.stderr


def test_an_unknown_topic_profile_is_one_line(run_dir, tmp_path):
    with pytest.raises(UnknownProfile, match="ros1"):
        profile("ros1")
    p = _cli("export", str(run_dir), "--mcap", str(tmp_path / "x.mcap"), "--profile", "ros1")
    assert p.returncode == 2 and p.stderr.count("\n") == 1
    assert "unknown topic profile 'ros1' (known: crazyswarm2, px4)" in p.stderr
    from quavmj.config.schema import ConfigError

    with pytest.raises(ConfigError, match="output.mcap_profile"):
        quavmj.load_scenario("paper", {"output.mcap_profile": "mavros"})
    from quavmj.outputs.mcap.topics import PROFILES

    assert set(PROFILES) == {"crazyswarm2", "px4"}  # the scenario key's check lists the same


def test_a_target_that_cannot_be_written_is_one_line(run_dir, tmp_path):
    for target, why in ((tmp_path / "no" / "x.mcap", "no such directory"), (tmp_path, "is a directory")):
        p = _cli("export", str(run_dir), "--mcap", str(target))
        assert p.returncode == 2 and p.stderr.count("\n") == 1 and why in p.stderr, p.stderr
    if os.geteuid() != 0:  # root writes anywhere
        locked = tmp_path / "ro"
        locked.mkdir(mode=0o500)
        p = _cli("export", str(run_dir), "--mcap", str(locked / "x.mcap"))
        assert p.returncode == 2 and "not writable" in p.stderr


def test_a_failed_export_leaves_nothing(run_dir, tmp_path, monkeypatch):
    from quavmj.outputs.mcap.container import McapFile

    def broken(self, *args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(McapFile, "write_chunk", broken)
    with pytest.raises(OSError, match="cannot write"):
        export_run_dir(run_dir, tmp_path / "x.mcap", control_every=1)
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------------
# Slow: the 40 s paper run, and a packaged reader


@pytest.mark.slow
def test_the_paper_run_exports_every_topic_with_poses_exact(tmp_path):
    res = quavmj.run("paper", overrides={"output.mcap": True}, out_dir=tmp_path / "paper")
    z = np.load(tmp_path / "paper" / "timeseries.npz")
    msgs = _read(tmp_path / "paper" / MCAP_NAME)
    per_agent = ["pose", "odom", "wrench", "reference", "margin/position", "margin/velocity", "margin/attitude",
                 "margin/rate", "transmit/p", "transmit/att"]
    assert sorted(msgs) == sorted(["/clock", "/tf", "/leader/reference", "/leader/velocity",
                                   *(f"/cf{i + 1}/{t}" for i in range(4) for t in per_agent)])
    for i in range(4):
        pose = msgs[f"/cf{i + 1}/pose"]
        assert len(pose) == 4000
        np.testing.assert_array_equal([_xyz(m[1].pose.position) for m in pose], z["pos"][:, i])
        assert len(msgs[f"/cf{i + 1}/transmit/att"]) == res.summary["agents"][i]["triggers_att"]
    assert len(msgs["/clock"]) == 40_000


@pytest.mark.slow
def test_a_packaged_mcap_reader_opens_the_export(run_dir):
    """The ``mcap`` CLI's ``doctor`` where one is installed. Tried (Debian bookworm, apt-get update,
    December 2026): ``apt-cache search mcap``, ``plotjuggler``, ``foxglove`` list no MCAP reader
    (``python3-rosbag`` reads ROS 1 bags only), so this skips unless one is on PATH."""
    import shutil

    tool = shutil.which("mcap")
    if tool is None:
        pytest.skip("no packaged MCAP reader installs here (apt-cache search mcap/plotjuggler/foxglove: none)")
    p = subprocess.run([tool, "doctor", str(run_dir / MCAP_NAME)], check=False, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr


@pytest.mark.slow
def test_a_rotor_run_over_a_lossy_network_exports_its_rotors_links_and_deliveries(tmp_path):
    """The optional topics from a real run's arrays (the synthetic test above assumes their names)."""
    out = tmp_path / "net"
    quavmj.run("paper", overrides={"duration": 1.0, "output.mcap": True, "airframe.model": "rotors",
                                   "network.enabled": True, "network.command_link": "radio",
                                   "network.commands.loss.kind": "bernoulli", "network.commands.loss.p": 0.3,
                                   "network.neighbours.loss.kind": "bernoulli", "network.neighbours.loss.p": 0.2},
               out_dir=out)
    z = np.load(out / "timeseries.npz")
    msgs = _read(out / MCAP_NAME)
    for i in range(4):
        np.testing.assert_array_equal([m[1].data for m in msgs[f"/cf{i + 1}/rotors"]], z["rotor_thrust"][:, i])
        for loop in ("p", "att"):
            got = [m[1].data for m in msgs[f"/cf{i + 1}/command_link/{loop}"]]
            np.testing.assert_array_equal(got, np.c_[z[f"delivered_{loop}"][:, i], z[f"dropped_{loop}"][:, i]])
    links = list(zip(z["link_from"], z["link_to"]))
    assert links
    for e, (j, i) in enumerate(links):
        got = [m[1].data for m in msgs[f"/cf{i + 1}/network/from_cf{j + 1}"]]
        expect = np.c_[z["link_sent"][:, e], z["link_delivered"][:, e], z["link_dropped"][:, e], z["link_age"][:, e],
                       z["link_live"][:, e]]
        np.testing.assert_array_equal(got, expect)
    assert z["link_dropped"][-1].sum() > 0 and z["dropped_p"][-1].sum() + z["dropped_att"][-1].sum() > 0


def test_without_the_mcap_extra_a_run_asking_for_it_is_refused_before_it_starts(tmp_path, monkeypatch):
    from quavmj.config.schema import ConfigError

    monkeypatch.setitem(sys.modules, "zstandard", None)  # as if not installed
    with pytest.raises(ConfigError, match=r"output.mcap: needs the mcap extra .*pip install 'quavmj\[mcap\]'"):
        quavmj.run("paper", overrides={"duration": 0.1, "output.mcap": True}, out_dir=tmp_path / "r")
    assert not (tmp_path / "r").exists()
