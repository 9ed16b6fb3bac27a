"""Meshcat scene: frame transform, rotor layout, segment poses, replay sampling, live publisher.

Geometry is checked through Drake's own transforms, and what the visualizer sent to Meshcat is
read back from Meshcat's scene tree (``_GetPackedTransform`` / ``_GetPackedProperty``, the
msgpack messages a browser would receive; Drake's own Meshcat tests read them the same way).
Tolerances: poses are products of a few 3x3 rotations in double precision, exact to ~1e-15 per
operation; 1e-12 leaves a wide margin and still catches any wrong sign or axis.
"""

from __future__ import annotations

import logging
import re

import numpy as np
import pytest
from meshcat_probe import sent_pose as _sent_pose
from meshcat_probe import sent_scale as _sent_scale
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from slung_drake.params import LoadParams, ParameterError, SceneStyle, VehicleParams
from slung_drake.physics.rotor import rotor_positions
from slung_drake.report.replay import frame_sample_indices, record_replay, save_replay_html
from slung_drake.simulation.record import FlightRecord
from slung_drake.view.live import SlungLoadMeshcatPublisher
from slung_drake.view.scene import X_WI, SlungLoadVisualizer, quad_pose, segment_pose, start_meshcat

TOL = 1e-12  # see module docstring


@pytest.fixture(scope="module")
def meshcat():
    # Port 0: an ephemeral port chosen by the OS, so parallel test runs never collide.
    return start_meshcat(0)


def _world(point_i) -> np.ndarray:
    return X_WI.multiply(np.asarray(point_i, dtype=float))


def test_paper_frame_is_shown_z_up_with_altitude_up():
    np.testing.assert_allclose(_world([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0], atol=TOL)
    assert np.linalg.det(X_WI.rotation().matrix()) == pytest.approx(1.0, abs=TOL)  # proper
    # Hover at altitude 2 m (z = -2) with the load hanging l below: on screen the quad is at
    # height 2 and the load at height 2 - l, i.e. below it.
    l = LoadParams().cable_length
    assert _world([0.0, 0.0, -2.0])[2] == pytest.approx(2.0, abs=TOL)
    assert _world([0.0, 0.0, -2.0 + l])[2] == pytest.approx(2.0 - l, abs=TOL)


def _rotors_in_world(position, euler) -> np.ndarray:
    x_wb = X_WI.multiply(quad_pose(position, euler))
    return np.array([x_wb.multiply(d) for d in rotor_positions(VehicleParams())])


def test_rotor_layout_is_plus_with_rotor_1_in_front():
    v = VehicleParams()
    d, h = v.arm_length, v.rotor_height
    rotors = _rotors_in_world([0.0, 0.0, -2.0], [0.0, 0.0, 0.0])
    # Rotor plane 7 mm above the CoG (h < 0 in z down); front +x, right (+y_I) is -y_W.
    np.testing.assert_allclose(rotors, [[d, 0, 2 - h], [0, -d, 2 - h], [-d, 0, 2 - h],
                                        [0, d, 2 - h]], atol=TOL)
    # Yaw +90 deg turns the nose to the east (+y_I): rotor 1 then sits at +y_I.
    yawed = _rotors_in_world([0.0, 0.0, -2.0], [0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(X_WI.inverse().multiply(yawed[0]), [0, d, -2 + h], atol=TOL)


@pytest.mark.parametrize("angle", [0.2, -0.3])
def test_attitude_signs_follow_aerospace_convention(angle):
    d = VehicleParams().arm_length
    # Positive pitch is nose up: the front rotor rises, the back one sinks, by d sin(theta).
    pitched = _rotors_in_world([0.0, 0.0, -2.0], [0.0, angle, 0.0])
    assert pitched[0, 2] - pitched[2, 2] == pytest.approx(2 * d * np.sin(angle), abs=TOL)
    # Positive roll is right side down: rotor 2 (right) sinks relative to rotor 4 (left).
    rolled = _rotors_in_world([0.0, 0.0, -2.0], [angle, 0.0, 0.0])
    assert rolled[3, 2] - rolled[1, 2] == pytest.approx(2 * d * np.sin(angle), abs=TOL)


def test_segment_pose_spans_the_segment():
    rng = np.random.default_rng(3)
    for _ in range(20):
        start, end = rng.normal(size=3), rng.normal(size=3)
        pose, length = segment_pose(start, end)
        assert length == pytest.approx(np.linalg.norm(end - start), abs=TOL)
        np.testing.assert_allclose(pose.multiply([0.0, 0.0, 0.0]), start, atol=TOL)
        np.testing.assert_allclose(pose.multiply([0.0, 0.0, length]), end, atol=TOL)
    # Degenerate piece: identity rotation and the strictly positive length floor.
    pose, length = segment_pose([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert 0.0 < length <= 1e-6
    np.testing.assert_allclose(pose.rotation().matrix(), np.eye(3), atol=TOL)


@pytest.mark.parametrize("times", [np.arange(0.0, 2.0, 0.01),
                                   np.cumsum(np.random.default_rng(1).uniform(0.001, 0.1, 60))])
def test_frames_hold_the_latest_sample(times):
    fps = 30.0
    indices = frame_sample_indices(times, fps)
    frame_times = times[0] + np.arange(indices.size) / fps
    assert indices.size == int(np.floor((times[-1] - times[0]) * fps + 1e-9)) + 1
    assert np.all(times[indices] <= frame_times + 1e-12)
    later = indices + 1 < times.size
    assert np.all(times[indices[later] + 1] > frame_times[later])


def _swing_trajectory(count: int = 90, horizon: int = 5) -> FlightRecord:
    """Quad drifting in +x at altitude 2 m, load swinging in the x-z plane."""
    t = np.linspace(0.0, 3.0, count)
    l = LoadParams().cable_length
    quad = np.stack([0.5 * t, 0 * t, -2.0 + 0 * t], axis=1)
    swing = 0.4 * np.cos(2.8 * t)
    load = quad + np.stack([l * np.sin(swing), 0 * t, l * np.cos(swing)], axis=1)
    euler = np.stack([0 * t, 0.1 * np.sin(t), 0 * t], axis=1)
    steps = np.linspace(0.0, 1.0, horizon + 1)[None, :, None] * np.array([0.5, 0.0, 0.0])
    return FlightRecord(t, quad, load, quad_euler=euler, predicted_quad=quad[:, None, :] + steps,
                        predicted_load=load[:, None, :] + steps)


def test_draw_frame_sends_the_pose_of_every_moving_part(meshcat):
    viz = SlungLoadVisualizer(meshcat)
    quad, euler, load = np.array([1.0, 2.0, -3.0]), np.array([0.1, -0.2, 0.3]), None
    load = quad + np.array([0.3, -0.2, np.sqrt(1.5**2 - 0.13)])
    prediction = np.array([[0.0, 0.0, -2.0], [1.0, 0.0, -2.0], [1.0, 1.0, -2.5]])
    viz.draw_frame(quad, euler, load, predicted_quad=prediction)
    root = "/slung_load"
    # Root = the single fixed paper-to-world transform.
    np.testing.assert_allclose(_sent_pose(meshcat, root).GetAsMatrix4(), X_WI.GetAsMatrix4(),
                               atol=TOL)
    np.testing.assert_allclose(_sent_pose(meshcat, f"{root}/quad").GetAsMatrix4(),
                               quad_pose(quad, euler).GetAsMatrix4(), atol=TOL)
    np.testing.assert_allclose(_sent_pose(meshcat, f"{root}/load").translation(), load, atol=TOL)
    # The cable, a unit piece along local z, starts at the CoG and ends at the load.
    cable, scale = _sent_pose(meshcat, f"{root}/cable"), _sent_scale(meshcat, f"{root}/cable")
    np.testing.assert_allclose(cable.multiply([0.0, 0.0, scale[2]]), load, atol=TOL)
    np.testing.assert_allclose(cable.translation(), quad, atol=TOL)
    for j in range(2):
        piece = f"{root}/prediction/quad/piece_{j}"
        end = _sent_pose(meshcat, piece).multiply([0.0, 0.0, _sent_scale(meshcat, piece)[2]])
        np.testing.assert_allclose(end, prediction[j + 1], atol=TOL)
    for i in range(1, 5):
        assert meshcat.HasPath(f"{root}/quad/rotor_{i}")
    assert meshcat.HasPath(f"{root}/ground") and not meshcat.HasPath(f"{root}/prediction/load")


def test_record_replay_draws_each_frame_and_ends_on_the_last_sample(meshcat):
    trajectory = _swing_trajectory()
    fps = 20.0
    frames = record_replay(meshcat, trajectory, fps=fps, prefix="replay",
                           reference_path=trajectory.quad_position[::9])
    indices = frame_sample_indices(trajectory.t, fps)
    assert frames == indices.size
    last = indices[-1]
    # Recording also sends each frame live, so the scene holds the last frame's poses.
    np.testing.assert_allclose(_sent_pose(meshcat, "/replay/load").translation(),
                               trajectory.load_position[last], atol=TOL)
    horizon = trajectory.predicted_load.shape[1] - 1
    assert meshcat.HasPath(f"/replay/prediction/load/piece_{horizon - 1}")
    assert meshcat.HasPath("/replay/reference")
    # The animation is stored at the requested rate: replay time 1 s is frame 20.
    animation = meshcat.get_mutable_recording()
    assert animation.frames_per_second() == fps and animation.frame(1.0) == 20
    html = meshcat.StaticHtml()
    assert "<html" in html.lower() and len(html) > 100_000  # the page embeds the three.js app


def test_saved_replay_page_is_self_contained(meshcat, tmp_path):
    record_replay(meshcat, _swing_trajectory(count=20), fps=10.0, prefix="saved")
    page = save_replay_html(meshcat, tmp_path / "replay.html")
    html = page.read_text(encoding="utf-8")
    assert html == meshcat.StaticHtml()
    # Inline scripts only: the page must open without a server or a network.
    assert "<script" in html and re.search(r"<script[^>]*\bsrc\s*=", html) is None


def test_overlaid_replays_share_the_replay_clock(meshcat):
    long, short = _swing_trajectory(count=90), _swing_trajectory(count=30)
    short = FlightRecord(short.t[:15], short.quad_position[:15] + 1.0,
                         short.load_position[:15] + 1.0, quad_euler=short.quad_euler[:15])
    fps = 10.0
    frames = record_replay(meshcat, {"nmpc": long, "lqr": short}, fps=fps)
    assert frames == frame_sample_indices(long.t, fps).size  # the longer flight sets the length
    for name, flight in (("nmpc", long), ("lqr", short)):
        last = frame_sample_indices(flight.t, fps)[-1]
        np.testing.assert_allclose(_sent_pose(meshcat, f"/{name}/load").translation(),
                                   flight.load_position[last], atol=TOL)
    with pytest.raises(ParameterError, match=r"record_replay\.trajectory is an empty mapping"):
        record_replay(meshcat, {})


def test_publisher_draws_its_inputs_during_a_simulation(meshcat):
    viz = SlungLoadVisualizer(meshcat, prefix="live")
    builder = DiagramBuilder()
    publisher = builder.AddSystem(SlungLoadMeshcatPublisher(viz, publish_period=0.05))
    quad, euler, load = [0.5, -1.0, -2.0], [0.0, 0.1, 0.2], [0.6, -1.0, -0.5]
    for name, value in (("quad_position", quad), ("quad_euler", euler), ("load_position", load)):
        source = builder.AddSystem(ConstantVectorSource(np.array(value)))
        builder.Connect(source.get_output_port(), publisher.GetInputPort(name))
    assert publisher.num_input_ports() == 4 and publisher.num_output_ports() == 0  # slack: optional
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.12)
    np.testing.assert_allclose(_sent_pose(meshcat, "/live/load").translation(), load, atol=TOL)
    np.testing.assert_allclose(_sent_pose(meshcat, "/live/quad").GetAsMatrix4(),
                               quad_pose(quad, euler).GetAsMatrix4(), atol=TOL)


def test_bad_input_is_rejected_with_field_and_range(meshcat):
    good = _swing_trajectory(count=10)
    with pytest.raises(ParameterError, match=r"FlightRecord\.load_position .*shape \(10, 2\)"):
        FlightRecord(good.t, good.quad_position, good.load_position[:, :2])
    with pytest.raises(ParameterError, match=r"FlightRecord\.t .*strictly increasing"):
        FlightRecord(good.t[::-1], good.quad_position, good.load_position)
    with pytest.raises(ParameterError, match=r"FlightRecord\.quad_euler .*non-finite"):
        FlightRecord(good.t, good.quad_position, good.load_position,
                     quad_euler=good.quad_euler * np.nan)
    with pytest.raises(ParameterError, match=r"FlightRecord\.predicted_quad .*\(10, any, 3\)"):
        FlightRecord(good.t, good.quad_position, good.load_position,
                     predicted_quad=good.predicted_quad[:5])
    without_attitude = FlightRecord(good.t, good.quad_position, good.load_position)
    with pytest.raises(ParameterError, match=r"flights \['slung_load'\] have no quad_euler"):
        record_replay(meshcat, without_attitude)
    with pytest.raises(ParameterError, match=r"reference_path has 1 point"):
        record_replay(meshcat, good, reference_path=good.quad_position[:1])
    with pytest.raises(ParameterError, match=r"fps = 0\.0 .*\(0, 1000\]"):
        frame_sample_indices(good.t, 0.0)
    with pytest.raises(ParameterError, match=r"SceneStyle\.load_radius = -1.*\(0, inf\)"):
        SceneStyle(load_radius=-1.0)
    with pytest.raises(ParameterError, match=r"start_meshcat\.port = 80 .*\[1024, 65535\]"):
        start_meshcat(80)
    with pytest.raises(ParameterError, match=r"publish_period = 0 .*\(0, inf\)"):
        SlungLoadMeshcatPublisher(None, publish_period=0)


@pytest.mark.parametrize("announce", [True, False])
def test_a_private_server_starts_without_drakes_listening_line(announce: bool, caplog) -> None:
    drake_log = logging.getLogger("drake")
    with caplog.at_level(logging.INFO, logger="drake"):
        start_meshcat(0, announce=announce)
        assert drake_log.level == logging.INFO  # restored after the quiet start
    heard = [r.getMessage() for r in caplog.records if "listening" in r.getMessage()]
    assert len(heard) == (1 if announce else 0), heard
