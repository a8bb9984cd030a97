"""Tests of quavmj.outputs.rerun.recorder: the .rrd read back with rerun's own reader."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from quavmj.outputs.rerun import recorder as recording
from quavmj.outputs.rerun import viewer as recording_viewer
from quavmj.outputs.rerun import world as recording_world
from quavmj.outputs.rerun.file import write_recording
from quavmj.outputs.rerun.recorder import QuadGeometry, held_rows, logged_rows

STAND_IN_XML = """
<mujoco model="stand_in">
  <worldbody>
    <body name="core" pos="0 0 1">
      <inertial pos="0 0 0" mass="2.0" diaginertia="0.01 0.01 0.02"/>
      <geom name="frame" type="box" size="0.1 0.05 0.02" rgba="0.2 0.2 0.2 1"/>
      <geom name="arm" type="capsule" fromto="0 0 0 0.2 0 0" size="0.01"/>
      <geom name="rotor" type="cylinder" pos="0.2 0 0.02" size="0.1 0.003"/>
      <geom name="battery" type="ellipsoid" pos="0 0 -0.03" size="0.03 0.02 0.01"/>
      <body name="child" pos="0 0.1 0">
        <geom name="nub" type="sphere" size="0.01" mass="0.5"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def synthetic_series(T: int = 2001, N: int = 3, h: float = 0.001, seed: int = 0,
                     p_trigger: float = 0.03, att_trigger: float = 0.2) -> dict[str, np.ndarray]:
    """A run-shaped series (names and shapes of docs/run-directory.md, plus paper-controller signals)."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) * h
    tt = t[:, None, None]
    offsets = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0]] * 3)[:N]
    leader = np.stack([np.sin(0.2 * t), np.cos(0.2 * t), 0.1 * t], axis=1)
    ref = leader[:, None, :] + offsets[None]
    pos = ref + 0.05 * np.sin(3 * tt + np.arange(3)) * np.exp(-0.2 * tt)
    vel = np.gradient(pos, h, axis=0)
    euler = 0.1 * np.sin(2 * tt + np.arange(3) + np.arange(N)[:, None])
    phi, th, psi = euler[..., 0] / 2, euler[..., 1] / 2, euler[..., 2] / 2
    quat = np.stack([
        np.cos(phi) * np.cos(th) * np.cos(psi) + np.sin(phi) * np.sin(th) * np.sin(psi),
        np.sin(phi) * np.cos(th) * np.cos(psi) - np.cos(phi) * np.sin(th) * np.sin(psi),
        np.cos(phi) * np.sin(th) * np.cos(psi) + np.sin(phi) * np.cos(th) * np.sin(psi),
        np.cos(phi) * np.cos(th) * np.sin(psi) - np.sin(phi) * np.sin(th) * np.cos(psi),
    ], axis=-1)
    trigger_p = rng.random((T, N)) < p_trigger
    trigger_att = rng.random((T, N)) < att_trigger
    trigger_p[0] = trigger_att[0] = True
    # Held commands change exactly at their trigger rows (zero-order hold).
    thrust = 13.7 + rng.normal(size=(T, N))
    thrust = np.take_along_axis(thrust, np.maximum.accumulate(
        np.where(trigger_p, np.arange(T)[:, None], 0), axis=0), axis=0)
    torque = rng.normal(size=(T, N, 3)) * 0.01
    last = np.maximum.accumulate(np.where(trigger_att, np.arange(T)[:, None], 0), axis=0)
    torque = np.take_along_axis(torque, last[..., None].repeat(3, axis=2), axis=0)
    ones = np.ones((T, N, 3))
    s = dict(
        t=t, pos=pos, vel=vel, euler=euler, omega=np.gradient(euler, h, axis=0), quat=quat,
        leader=leader, ref_pos=ref, thrust=thrust, torque=torque,
        dist_true_p=0.5 * np.sin(tt + np.arange(3)) * ones,
        dist_est_p=0.5 * np.sin(tt - 0.05 + np.arange(3)) * ones,
        dist_true_att=0.2 * np.cos(tt) * ones, dist_est_att=0.2 * np.cos(tt - 0.05) * ones,
        trigger_p=trigger_p, trigger_att=trigger_att,
        lo_p1=ref - 4.0, hi_p1=ref + 4.0, lo_p2=-3.0 * ones, hi_p2=3.0 * ones,
        lo_att1=-0.5 * ones, hi_att1=0.5 * ones, lo_att2=-3.0 * ones, hi_att2=3.0 * ones,
        dist_force=1.4 * 0.5 * np.sin(tt + np.arange(3)) * ones,
        e1=pos - ref, e2=vel - 0.01, e_att1=euler * 0.5, e_att2=euler * 0.1,
        eps_p=80 * (1 - np.exp(-t))[:, None] * np.ones(N), eps_att=np.full((T, N), 50.0),
        trig_err_p=np.abs(np.sin(50 * tt[..., 0])) * np.ones(N), trig_thr_p=np.full((T, N), 0.5),
        trig_err_att=np.abs(np.cos(70 * tt[..., 0])) * np.ones(N), thr_att=np.full((T, N), 0.6),
        count_p=np.cumsum(trigger_p, axis=0), count_att=np.cumsum(trigger_att, axis=0),
        u_p=thrust[..., None] * ones, omega_p=np.sin(tt) * ones,
        u_att=torque * 10, omega_att=np.cos(tt) * ones,
        margin_p1=1.9 + 0 * t[:, None] * np.ones(N), margin_att1=(0.1 + 0.01 * tt) * ones,
    )
    return s


@pytest.fixture(scope="module")
def geometry(tmp_path_factory) -> QuadGeometry:
    xml = tmp_path_factory.mktemp("geom") / "stand_in.xml"
    xml.write_text(STAND_IN_XML)
    return QuadGeometry.from_mjcf(xml)


def read_rows(path: Path) -> tuple[RrdReader, dict[str, list]]:
    """Temporal chunks per entity path of the first recording store."""
    reader = RrdReader(str(path))
    chunks: dict[str, list] = {}
    for c in reader.stream().to_chunks():
        if not c.is_static:
            chunks.setdefault(c.entity_path, []).append(c)
    return reader, chunks


def column(chunks: list, name: str) -> np.ndarray:
    """Concatenate one column over an entity's chunks, sorted by sim_time."""
    t, v = [], []
    for c in chunks:
        rb = c.to_record_batch()
        t.append(rb.column("sim_time").cast(pa.int64()).to_numpy() / 1e9)
        if name == "sim_time":
            v.append(t[-1])
        elif name == "step":
            v.append(rb.column("step").to_numpy())
        else:
            col = rb.column(name)
            while pa.types.is_list(col.type) or pa.types.is_fixed_size_list(col.type):
                col = col.flatten()  # list<fixed_size_list<float32>[3]> -> float32
            v.append(col.to_numpy().reshape(rb.num_rows, -1))
    t, v = np.concatenate(t), np.concatenate(v)
    return v[np.argsort(t, kind="stable")]


def n_rows(chunks: list) -> int:
    return sum(c.num_rows for c in chunks)


@pytest.fixture(scope="module")
def written(tmp_path_factory, geometry):
    s = synthetic_series()
    path = write_recording(tmp_path_factory.mktemp("rec") / "recording.rrd", s, geometry=geometry,
                           decimation=10, recording_id="test-run")
    return s, path, *read_rows(path)


def test_geometry_from_stand_in(geometry):
    kinds = {g.name: g.kind for g in geometry.shapes}
    assert kinds == {"frame": "box", "arm": "capsule", "rotor": "cylinder",
                     "battery": "ellipsoid", "nub": "sphere"}
    arm = next(g for g in geometry.shapes if g.name == "arm")
    # fromto 0..0.2 along x: centred at x = 0.1, relative to body core (which sits at z = 1).
    np.testing.assert_allclose(arm.pos, [0.1, 0.0, 0.0], atol=1e-12)
    nub = next(g for g in geometry.shapes if g.name == "nub")
    np.testing.assert_allclose(nub.pos, [0.0, 0.1, 0.0], atol=1e-12)
    assert geometry.mass == pytest.approx(2.5)  # subtree: core + child
    assert geometry.gravity == pytest.approx(9.81)


def test_geometry_from_packaged_quadrotor():
    g = QuadGeometry.from_mjcf()
    assert g.mass == pytest.approx(1.4)
    kinds = sorted(s.kind for s in g.shapes)
    assert kinds.count("cylinder") == 4 and kinds.count("capsule") == 4 and "box" in kinds


def test_entity_paths_and_timelines(written):
    s, path, reader, chunks = written
    N = s["pos"].shape[1]
    paths = set(reader.store().schema().entity_paths())
    for i in range(N):
        for e in (f"/world/quad_{i}", f"/world/quad_{i}/geom/frame", f"/world/quad_{i}/geom/rotor",
                  f"/world/quad_{i}/thrust", f"/world/quad_{i}/disturbance",
                  f"/world/constraints/quad_{i}", f"/world/trails/quad_{i}/head",
                  f"/world/trails/quad_{i}/past", f"/plots/quad_{i}/tracking/error",
                  *(f"/plots/quad_{i}/constraints/{g}" for g in ("position", "velocity", "attitude", "body_rates")),
                  *(f"/plots/quad_{i}/observers/{d}" for d in ("D1", "D2", "D1_error", "D2_error")),
                  f"/plots/quad_{i}/commands/thrust", f"/plots/quad_{i}/commands/torque",
                  f"/plots/transmissions/quad_{i}/position", f"/plots/transmissions/quad_{i}/attitude",
                  f"/plots/quad_{i}/triggers/position", f"/plots/quad_{i}/triggers/attitude",
                  f"/plots/quad_{i}/triggers/count/position", f"/plots/quad_{i}/triggers/count/attitude",
                  f"/plots/quad_{i}/barrier/eps", f"/plots/quad_{i}/barrier/margins",
                  f"/plots/quad_{i}/controller/e1", f"/plots/quad_{i}/controller/u_p"):
            assert e in paths, e
    assert {"/world", "/world/axes", "/world/leader", "/world/reference",
            "/world/trails/leader/head"} <= paths
    assert "/plots/quad_0/controller/count_p" not in paths  # counts come from trigger_p exactly
    rb = chunks["/world/quad_0"][0].to_record_batch()
    assert {"sim_time", "step"} <= set(rb.schema.names)
    assert rb.schema.field("sim_time").type == pa.duration("ns")


def test_row_counts_follow_decimation(written):
    s, _, _, chunks = written
    T = len(s["t"])
    rows = logged_rows(T, 10)
    assert len(rows) == (T - 1) // 10 + 1  # T = 2001: rows 0, 10, ..., 2000
    for e in ("/world/quad_1", "/world/reference", "/world/quad_2/thrust",
              "/plots/quad_2/constraints/velocity", "/plots/quad_0/controller/e1", "/plots/quad_1/observers/D1",
              "/plots/quad_1/triggers/position", "/plots/quad_2/barrier/margins", "/plots/quad_0/tracking/error"):
        assert n_rows(chunks[e]) == len(rows), e
    np.testing.assert_array_equal(column(chunks["/world/quad_1"], "step").ravel(), rows)
    np.testing.assert_allclose(column(chunks["/world/quad_1"], "sim_time").ravel(), s["t"][rows],
                               atol=1e-9)


def test_values_round_trip(written):
    s, _, _, chunks = written
    rows = logged_rows(len(s["t"]), 10)
    v = column(chunks["/plots/quad_2/constraints/velocity"], "Scalars:scalars")  # v relative to its bounds
    lo, hi = s["lo_p2"][rows, 2], s["hi_p2"][rows, 2]
    np.testing.assert_allclose(v, (2 * s["vel"][rows, 2] - hi - lo) / (hi - lo), atol=1e-12)
    e = column(chunks["/plots/quad_0/tracking/error"], "Scalars:scalars")  # mm
    np.testing.assert_allclose(e, 1e3 * (s["pos"][rows, 0] - s["ref_pos"][rows, 0]), atol=1e-9)
    d = column(chunks["/plots/quad_1/observers/D1"], "Scalars:scalars")  # D1 true xyz, est xyz
    np.testing.assert_allclose(d, np.concatenate([s["dist_true_p"][rows, 1], s["dist_est_p"][rows, 1]], axis=1),
                               atol=1e-12)
    d = column(chunks["/plots/quad_1/observers/D2_error"], "Scalars:scalars")
    np.testing.assert_allclose(d, s["dist_est_att"][rows, 1] - s["dist_true_att"][rows, 1], atol=1e-12)
    tr = column(chunks["/plots/quad_2/triggers/attitude"], "Scalars:scalars")
    np.testing.assert_allclose(tr.ravel(), s["trig_err_att"][rows, 2] / s["thr_att"][rows, 2], atol=1e-12)
    m = column(chunks["/plots/quad_2/barrier/margins"], "Scalars:scalars")  # each group's min margin / k
    k = 0.5 * (s["hi_att1"][rows, 2] - s["lo_att1"][rows, 2])
    np.testing.assert_allclose(m[:, 0], s["margin_p1"][rows, 2], atol=1e-12)  # (T, N): no bound per axis to divide by
    assert m.shape[1] == 2  # only the groups the run has margins of: p1, att1
    np.testing.assert_allclose(m[:, 1], (s["margin_att1"][rows, 2] / k).min(axis=1), atol=1e-12)
    tr = column(chunks["/world/quad_1"], "Transform3D:translation").reshape(-1, 3)
    np.testing.assert_allclose(tr, s["pos"][rows, 1], atol=1e-5)  # float32 in the file
    q = column(chunks["/world/quad_1"], "Transform3D:quaternion").reshape(-1, 4)
    np.testing.assert_allclose(q, s["quat"][rows, 1][:, [1, 2, 3, 0]], atol=1e-6)
    # Arrows are drawn in the body frame: rotated back to the world they are the applied force.
    v = column(chunks["/world/quad_1/disturbance"], "Arrows3D:vectors").reshape(-1, 3)
    w, u = s["quat"][rows, 1, :1], s["quat"][rows, 1, 1:]
    world = v + 2 * np.cross(u, np.cross(u, v) + w * v)
    np.testing.assert_allclose(world, s["dist_force"][rows, 1] * recording_world.DIST_ARROW_M_PER_N,
                               atol=1e-5)
    f = column(chunks["/world/quad_1/thrust"], "Arrows3D:vectors").reshape(-1, 3)
    hover = 2.5 * 9.81  # the stand-in's subtree mass times |g|
    np.testing.assert_allclose(f[:, 2], s["thrust"][rows, 1] * recording_world.THRUST_ARROW_M / hover,
                               rtol=1e-6)
    assert not f[:, :2].any()


def test_trigger_events_are_exact(written):
    s, _, _, chunks = written
    T = len(s["t"])
    for i in range(s["pos"].shape[1]):
        P = f"/plots/quad_{i}"
        for loop, grp, cmd in (("p", "position", "thrust"), ("att", "attitude", "torque")):
            trig = s[f"trigger_{loop}"][:, i]
            # every transmission instant is a marker of the raster, at its own step, at y = i +- 0.2
            R = f"/plots/transmissions/quad_{i}/{grp}"
            sent = column(chunks[R], "step").ravel()
            np.testing.assert_array_equal(sent, np.flatnonzero(trig))
            y = column(chunks[R], "Scalars:scalars").ravel()
            np.testing.assert_array_equal(y, i + (0.2 if loop == "p" else -0.2))
            count = column(chunks[f"{P}/triggers/count/{grp}"], "Scalars:scalars").ravel()
            steps = column(chunks[f"{P}/triggers/count/{grp}"], "step").ravel()
            assert count[-1] == trig.sum() and steps[-1] == T - 1
            np.testing.assert_array_equal(count, np.cumsum(trig)[steps])
        # sparse position triggers: the count staircase is logged at exactly the trigger rows
        steps = column(chunks[f"{P}/triggers/count/position"], "step").ravel()
        np.testing.assert_array_equal(steps, np.union1d(np.flatnonzero(s["trigger_p"][:, i]),
                                                        [0, T - 1]))


def test_held_commands_are_the_exact_staircase(written):
    s, _, _, chunks = written
    F = column(chunks["/plots/quad_1/commands/thrust"], "Scalars:scalars").ravel()
    steps = column(chunks["/plots/quad_1/commands/thrust"], "step").ravel()
    # Reconstruct the 1 kHz thrust by holding each logged value until the next logged row.
    held = F[np.searchsorted(steps, np.arange(len(s["t"])), side="right") - 1]
    np.testing.assert_array_equal(held, s["thrust"][:, 1])
    assert len(steps) < len(s["t"]) // 10


def test_generic_controller_signals(written):
    s, _, _, chunks = written
    rows = logged_rows(len(s["t"]), 10)
    # continuous ones: an entity each (a legend lists what its view draws)
    c = column(chunks["/plots/quad_2/controller/e2"], "Scalars:scalars")
    np.testing.assert_allclose(c, s["e2"][rows, 2], atol=1e-12)
    # a held one (u_p changes only at position triggers) is its own exact staircase
    steps = column(chunks["/plots/quad_2/controller/u_p"], "step").ravel()
    u = column(chunks["/plots/quad_2/controller/u_p"], "Scalars:scalars")
    held = u[np.searchsorted(steps, np.arange(len(s["t"])), side="right") - 1]
    np.testing.assert_array_equal(held, s["u_p"][:, 2])


def test_held_rows():
    v = np.array([1.0, 1.0, 2.0, 2.0, 2.0, 3.0, 3.0])
    np.testing.assert_array_equal(held_rows(v), [0, 2, 5, 6])


def blueprint_views(reader: RrdReader) -> list[dict]:
    """The saved blueprint's views: class, name, origin and content query expressions."""
    (bp,) = reader.blueprints()
    views: dict[str, dict] = {}
    for c in reader.stream(store=bp).to_chunks():
        rb = c.to_record_batch()
        parts = c.entity_path.strip("/").split("/")
        if parts[0] != "view":
            continue
        v = views.setdefault(parts[1], {"queries": ["$origin/**"]})
        for col, key in (("ViewBlueprint:class_identifier", "class"), ("ViewBlueprint:display_name", "name"),
                         ("ViewBlueprint:space_origin", "origin"), ("ViewContents:query", "queries")):
            if col in rb.schema.names:
                vals = [x for x in rb.column(col).to_pylist() if x]
                if vals:
                    v[key] = vals[-1] if key == "queries" else vals[-1][0]
    return list(views.values())


def query_matches(queries: list[str], origin: str, paths: set[str]) -> set[str]:
    """The entity paths a view's query selects, as rerun's entity path filters do: ``+ expr`` /
    ``- expr`` / ``expr``, ``$origin`` substituted, a trailing ``/**`` for a subtree; no other
    wildcard (a ``*`` inside a path matches only a literal ``*``)."""
    def hit(expr: str, p: str) -> bool:
        expr = "/" + expr.replace("$origin", origin.strip("/")).strip("/")
        if expr.endswith("/**"):
            root = expr[:-3]
            return p == root or p.startswith(root.rstrip("/") + "/")
        return p == expr
    out: set[str] = set()
    for line in queries:
        line = line.strip()
        sign, expr = (line[0], line[1:].strip()) if line[:1] in "+-" else ("+", line)
        sel = {p for p in paths if hit(expr, p)}
        out = out | sel if sign == "+" else out - sel
    return out


def data_entities(reader: RrdReader) -> set[str]:
    """Entities with logged (temporal) data."""
    return {c.entity_path for c in reader.stream().to_chunks() if not c.is_static and c.num_rows}


def static_styles(reader: RrdReader) -> dict[str, dict[str, list]]:
    """Each entity's static series style: names and colours (SeriesLines or SeriesPoints)."""
    out: dict[str, dict[str, list]] = {}
    for c in reader.stream().to_chunks():
        if not c.is_static:
            continue
        rb = c.to_record_batch()
        for arch in ("SeriesLines", "SeriesPoints"):
            for f in ("names", "colors"):
                if f"{arch}:{f}" in rb.schema.names:
                    out.setdefault(c.entity_path, {})[f] = rb.column(f"{arch}:{f}").to_pylist()[-1]
    return out


def test_query_matcher_rejects_a_wildcard_inside_a_path():
    paths = {"/plots/quad_0/triggers/count/position", "/plots/quad_0/triggers/count/attitude"}
    assert not query_matches(["plots/*/triggers/count/**"], "plots", paths)  # the issue-18 bug
    assert query_matches(["$origin/**"], "plots/quad_0/triggers/count", paths) == paths
    assert query_matches(["$origin/**", "- $origin/attitude"], "plots/quad_0/triggers/count", paths) == {
        "/plots/quad_0/triggers/count/position"}


def test_blueprint_is_saved(written):
    s, _, reader, _ = written
    assert len(reader.recordings()) == 1
    (bp,) = reader.blueprints()
    values: dict[str, list] = {}
    for c in reader.stream(store=bp).to_chunks():
        rb = c.to_record_batch()
        for name in ("ViewBlueprint:display_name", "ViewBlueprint:space_origin",
                     "ContainerBlueprint:display_name", "EyeControls3D:look_target",
                     "SeriesLines:visible_series", "EntityBehavior:visible"):
            if name in rb.schema.names:
                values.setdefault(name, []).extend(rb.column(name).to_pylist())
    flat = {k: {x for v in vs if v for x in v} if k != "EyeControls3D:look_target" else vs
            for k, vs in values.items()}
    assert "Formation (3D)" in flat["ViewBlueprint:display_name"]
    assert {"world", "plots/transmissions", "plots/quad_0/constraints/velocity", "plots/quad_2/commands/torque"} <= {
        o.strip("/") for o in flat["ViewBlueprint:space_origin"]}
    assert {f"agent {i} (QUAV {i + 1})" for i in range(s["pos"].shape[1])} <= flat["ContainerBlueprint:display_name"]
    assert {"Tracking", "Constraints", "Observers", "Triggers", "Barrier", "Controller"} <= flat[
        "ContainerBlueprint:display_name"]
    assert flat["EyeControls3D:look_target"]  # a camera framing the formation
    assert "SeriesLines:visible_series" not in values  # no view hides series of a wider entity
    assert flat["EntityBehavior:visible"] == {False}  # the constraint boxes: off by default


def test_every_view_shows_logged_data_with_its_own_legend(written):
    _, _, reader, _ = written
    paths = data_entities(reader)
    styles = static_styles(reader)
    views = blueprint_views(reader)
    assert len(views) > 40
    for v in views:
        shown = query_matches(v["queries"], v["origin"], paths)
        assert shown, f"view {v['name']!r}: query {v['queries']} from {v['origin']!r} matches no logged entity"
        if v["class"] != "TimeSeries":
            continue
        names = [n for e in sorted(shown) for n in styles.get(e, {}).get("names", [])]
        colors = [c for e in sorted(shown) for c in styles.get(e, {}).get("colors", [])]
        assert names and all(n.strip() for n in names), v["name"]
        assert len(set(names)) == len(names), f"view {v['name']!r}: legend repeats a name: {names}"
        assert len(set(colors)) == len(colors), f"view {v['name']!r}: two series share a colour"


def test_settled_views_start_at_the_settle_time(tmp_path, geometry):
    s = synthetic_series(T=400, N=1)
    path = write_recording(tmp_path / "r.rrd", s, geometry=geometry, settle_s=0.2)
    reader = RrdReader(str(path))
    (bp,) = reader.blueprints()
    starts = []
    for c in reader.stream(store=bp).to_chunks():
        rb = c.to_record_batch()
        if "VisibleTimeRanges:ranges" in rb.schema.names:
            starts += [r["range"]["start"] for x in rb.column("VisibleTimeRanges:ranges").to_pylist() for r in x]
    assert starts and all(st == 200_000_000 for st in starts), starts  # ns of sim_time


def test_diverged_series_gives_a_valid_file(tmp_path, geometry):
    s = synthetic_series(T=757, N=2)
    s["pos"][700:] = np.nan  # the state blows up at row 700
    s["quat"][720:] = np.inf
    path = write_recording(tmp_path / "recording.rrd", s, geometry=geometry, decimation=10)
    exe = Path(sys.executable).parent / "rerun"
    if exe.is_file():
        r = subprocess.run([str(exe), "rrd", "verify", str(path)], capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 0, r.stderr
    _, chunks = read_rows(path)
    assert n_rows(chunks["/world/quad_0"]) == len(logged_rows(700, 10))
    assert column(chunks["/world/quad_0"], "step").max() == 699
    assert n_rows(chunks["/plots/transmissions/quad_1/position"]) == int(s["trigger_p"][:700, 1].sum())
    count = column(chunks["/plots/quad_1/triggers/count/attitude"], "Scalars:scalars").ravel()
    assert count[-1] == s["trigger_att"][:700, 1].sum()
    assert "/log" in chunks


@pytest.mark.parametrize("T", [1, 2, 40])
def test_minimal_series(tmp_path, geometry, T):
    """A controller that logs nothing but the state (and a run cut after one row) still records."""
    full = synthetic_series(T=40, N=2)
    s = {k: full[k][:T] for k in ("t", "pos", "quat", "thrust")}
    path = write_recording(tmp_path / "recording.rrd", s, geometry=geometry, decimation=10)
    reader, chunks = read_rows(path)
    assert n_rows(chunks["/world/quad_1"]) == len(logged_rows(T, 10))
    assert n_rows(chunks["/plots/quad_1/commands/thrust"]) >= 1
    assert "/plots/quad_0/constraints/velocity" not in chunks and "/world/leader" not in chunks
    assert len(reader.blueprints()) == 1


def test_bad_input_is_named(tmp_path, geometry):
    s = synthetic_series(T=50, N=2)
    bad = dict(s, vel=s["vel"][:, :1])
    with pytest.raises(ValueError, match="vel"):
        write_recording(tmp_path / "r.rrd", bad, geometry=geometry)
    with pytest.raises(ValueError, match="decimation"):
        write_recording(tmp_path / "r.rrd", s, geometry=geometry, decimation=0)
    with pytest.raises(ValueError, match="first row"):
        write_recording(tmp_path / "r.rrd", dict(s, pos=np.full_like(s["pos"], np.nan)),
                        geometry=geometry)
    with pytest.raises(ValueError, match="quat"):
        write_recording(tmp_path / "r.rrd", {k: s[k] for k in ("t", "pos")}, geometry=geometry)
    t = s["t"].copy()
    t[10] = t[9]
    with pytest.raises(ValueError, match="row 10"):
        write_recording(tmp_path / "r.rrd", dict(s, t=t), geometry=geometry)
    assert not list(tmp_path.iterdir())  # nothing written, no temp file left behind


def test_view_prints_the_command_without_display(tmp_path, geometry, monkeypatch, capsys):
    path = write_recording(tmp_path / "recording.rrd", synthetic_series(T=30, N=1),
                           geometry=geometry)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(recording_viewer.sys, "platform", "linux")
    assert recording.view(tmp_path) == path
    out = capsys.readouterr().out
    assert f"rerun {path}" in out and recording.RERUN_VERSION in out


def test_view_spawns_the_viewer_with_a_display(tmp_path, geometry, monkeypatch):
    path = write_recording(tmp_path / "recording.rrd", synthetic_series(T=30, N=1),
                           geometry=geometry)
    spawned = []
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(recording_viewer, "_rerun_exe", lambda: "/opt/rerun")
    monkeypatch.setattr(recording_viewer.subprocess, "Popen", lambda cmd, **kw: spawned.append(cmd))
    assert recording.view(path) == path
    assert spawned == [["/opt/rerun", "--bind", "127.0.0.1", str(path)]]  # loopback only (issue 20)


def test_rerun_cli_matches_pinned_minor():
    exe = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")
    if not Path(exe).is_file():
        pytest.skip("no rerun CLI installed")
    out = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=30).stdout
    assert ".".join(recording.RERUN_VERSION.split(".")[:2]) in out


# --------------------------------------------------------------------------------------------------
# Window by window (the runner streams the rows while the loop steps)
# --------------------------------------------------------------------------------------------------

#: Entities whose rows depend on the windows by design: held signals are logged at their change
#: rows and at each window's first row (values exact either way, checked separately).
HELD = ("/commands/thrust", "/commands/torque", "/triggers/count/", "/controller/")


def table(chunks: list) -> list[tuple]:
    """An entity's rows (step, then every data column as Python values), sorted by step."""
    rows = []
    for c in chunks:
        rb = c.to_record_batch()
        names = [n for n in rb.schema.names if n not in ("rerun.controls.RowId", "sim_time")]
        cols = [rb.column(n).to_pylist() for n in names]
        rows += list(zip(*cols))
    return sorted(rows, key=lambda r: r[0])


def write_in_windows(path: Path, s: dict, geometry: QuadGeometry, ends, decimation: int = 10) -> Path:
    T = len(s["t"])
    camera = np.concatenate([s["pos"].reshape(-1, 3), s["leader"]])[::7]
    rec = recording.Recorder(path, s["pos"].shape[1], decimation=decimation, geometry=geometry,
                             camera_points=camera, row_dt=float(np.median(np.diff(s["t"]))),
                             recording_id="test-run")
    source = lambda r0, r1: {k: v[r0:r1] for k, v in s.items()}  # noqa: E731
    for end in ends:
        rec.write(source, end)
    rec.write(source, T, final=True)
    return rec.close()


def assert_same_recording(one: dict, many: dict, s: dict,
                          sparse=lambda e: "torque" not in e and "attitude" not in e, spr: int = 1,
                          events: dict | None = None) -> None:
    """Every entity of ``one`` is in ``many``; the non-held ones row for row, value for value;
    the held ones exact at every logged row, exact staircases where sparse, same final row.
    ``spr``: physics steps per row (the ``step`` timeline is the physics step); ``events``: the
    run's every-step ``transmit_<loop>`` (the counts are then taken from them)."""
    T = len(s["t"])
    assert set(one) == set(many)
    for e in one:
        if not any(h in e for h in HELD):
            assert table(one[e]) == table(many[e]), e
            continue
        at = column(many[e], "step").ravel()
        vals = column(many[e], "Scalars:scalars")
        i = int(e.split("/quad_")[1].split("/")[0])
        if "/count/" in e and events is not None:
            loop = "p" if e.endswith("position") else "att"
            full = np.cumsum(events[f"transmit_{loop}"][:, i])
            if spr > 1:  # the count ends at the run's last step, after the last row: the run's total
                assert at[-1] == len(full) - 1 and vals[-1, 0] == full[-1], e
                at, vals = at[:-1], vals[:-1]
        assert (at % spr == 0).all(), e
        steps = at // spr  # the rows
        if "/count/" in e:
            loop = "p" if e.endswith("position") else "att"
            if events is None:
                truth = np.cumsum(s[f"trigger_{loop}"][:, i])
            else:  # transmissions up to each row's step
                truth = full[np.minimum(np.arange(T) * spr, len(full) - 1)]
        else:
            truth = s[e.rsplit("/", 1)[1]][:, i]  # commands/<key> or controller/<key>
        truth = truth.reshape(T, -1)
        np.testing.assert_array_equal(vals, truth[steps], err_msg=e)
        assert steps[-1] == T - 1, e
        # the staircase held between the logged rows is exact (a continuous controller array has a
        # row at every decimated row instead: not a staircase)
        if sparse(e) and ("/controller/" not in e or len(steps) < len(logged_rows(T, 10)) // 2):
            held = vals[np.searchsorted(steps, np.arange(T), side="right") - 1]
            np.testing.assert_array_equal(held, truth, err_msg=e)


def test_windows_give_the_same_recording(tmp_path, geometry, written):
    s, _, _, one = written
    # windows of 137 rows, of a single new row (held back: nothing to write), of 0 new rows
    path = write_in_windows(tmp_path / "recording.rrd", s, geometry, ends=(137, 138, 138, 900, 1543))
    reader, many = read_rows(path)
    assert_same_recording(one, many, s)
    assert len(reader.blueprints()) == 1


def test_windows_cut_a_diverged_series(tmp_path, geometry):
    s = synthetic_series(T=757, N=2)
    s["pos"][700:] = np.nan
    one = read_rows(write_recording(tmp_path / "one.rrd", s, geometry=geometry, decimation=10))[1]
    # row 700 arrives first as the held-back row of the window ending at 701
    path = write_in_windows(tmp_path / "many.rrd", s, geometry, ends=(300, 699, 701, 750))
    _, many = read_rows(path)
    assert column(many["/world/quad_0"], "step").max() == 699
    assert "/log" in many
    cut = {k: v[:700] for k, v in s.items()}
    del one["/log"], many["/log"]
    assert_same_recording(one, many, cut)


def test_recorder_refuses_out_of_order_use(tmp_path, geometry):
    s = synthetic_series(T=50, N=2)
    source = lambda r0, r1: {k: v[r0:r1] for k, v in s.items()}  # noqa: E731
    rec = recording.Recorder(tmp_path / "r.rrd", 2, geometry=geometry)
    rec.write(source, 20)
    with pytest.raises(RuntimeError, match="before the last row"):
        rec.close()
    with pytest.raises(ValueError, match="3 agents|expected 30 and 3"):
        recording.Recorder(tmp_path / "q.rrd", 3, geometry=geometry).write(source, 30)
    rec.abort()
    assert not list(tmp_path.iterdir())  # no file, no temp file


def test_background_recorder_writes_while_fed(tmp_path, geometry, written):
    from quavmj.outputs.rerun.writer_thread import BackgroundRecorder

    s, _, _, one = written
    T = len(s["t"])
    rec = recording.Recorder(tmp_path / "recording.rrd", s["pos"].shape[1], decimation=10,
                             geometry=geometry, row_dt=0.001, recording_id="test-run")
    bg = BackgroundRecorder(rec, lambda r0, r1: {k: v[r0:r1] for k, v in s.items()}, total_rows=T,
                            min_rows=300)
    for end in range(100, T, 100):  # as the runner drives it: a chunk (GIL released), its rows
        bg.stepping()
        time.sleep(0.04)
        bg.feed(end)
    path = bg.finish(T)
    assert rec.windows >= 2  # windows were written while "stepping", not all at the end
    assert_same_recording(one, read_rows(path)[1], s)


def test_background_recorder_failures_leave_no_file(tmp_path, geometry):
    from quavmj.outputs.rerun.writer_thread import BackgroundRecorder

    s = synthetic_series(T=400, N=2)

    def broken(r0, r1):
        raise OSError("disk full")

    bg = BackgroundRecorder(recording.Recorder(tmp_path / "a.rrd", 2, geometry=geometry), broken)
    with pytest.raises(OSError, match="disk full"):
        bg.finish(400)
    bg = BackgroundRecorder(recording.Recorder(tmp_path / "b.rrd", 2, geometry=geometry),
                            lambda r0, r1: {k: v[r0:r1] for k, v in s.items()}, min_rows=10)
    bg.feed(200)
    bg.abort()
    assert not list(tmp_path.iterdir())
