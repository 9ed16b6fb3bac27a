"""The team's Meshcat scene, live publisher, replay and figures.

Small team records are built by hand (three vehicles around a rigid triangle that climbs,
yaws and rocks; two around a point payload), and what the scene sent to Meshcat is read back
from its scene tree (``_GetPackedTransform`` / ``_GetPackedProperty`` / ``_GetPackedObject``,
the msgpack a browser would receive, as tests/test_visualization.py does). Poses are checked
against the payload's ZYX attitude computed independently (Drake's ``RollPitchYaw``)
to 1e-12: a few products of 3x3 rotations in double precision, so any wrong sign or axis
shows. The figures are checked by their pixel size and content, not by eye.
"""

from __future__ import annotations

import re

import msgpack
import numpy as np
import pytest
from matplotlib import image
from meshcat_probe import sent_pose, sent_scale
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Selector, SelectorParams

from slung_drake.layouts import NUM_PLANT_STATES, PlantState
from slung_drake.params import ParameterError, PayloadParams, VehicleParams
from slung_drake.report.plots import DPI
from slung_drake.report.replay import frame_sample_indices, save_replay_html
from slung_drake.report.team_plots import (
    least_vehicle_distance,
    plot_team_paths,
    plot_team_time_histories,
    team_time_histories_figure,
)
from slung_drake.report.team_replay import record_team_replay
from slung_drake.simulation.team_record import TeamRecord
from slung_drake.view.scene import X_WI, quad_pose, start_meshcat
from slung_drake.view.team_scene import (
    TeamMeshcatPublisher,
    TeamVisualizer,
    add_team_live_view,
    triangle_corners,
)

TOL = 1e-12  # see module docstring
VEHICLE = VehicleParams()
SIDE = 0.8
TRIANGLE = PayloadParams(kind="rigid", shape="triangle", size=(SIDE * np.sqrt(3) / 2, SIDE, 0.04))
POINT = PayloadParams(kind="point", shape="point", size=(0.25, 0.25, 0.25))


def _rotation(rpy: np.ndarray) -> np.ndarray:
    """``Rz(psi) Ry(theta) Rx(phi)`` from Drake, not from the code under test."""
    return RollPitchYaw(rpy).ToRotationMatrix().matrix()


@pytest.fixture(scope="module")
def meshcat():
    return start_meshcat(0, announce=False)


def _team_record(payload: PayloadParams, attachments: np.ndarray, count: int = 60,
                 duration: float = 2.0, shift: float = 0.0) -> TeamRecord:
    """Vehicles 1 m out and 1.5 m above their attachments while the payload moves in x."""
    t = np.linspace(0.0, duration, count)
    k, n = t.size, attachments.shape[0]
    position = np.stack([0.4 * t + shift, 0.1 * np.sin(t), -2.0 - 0.2 * t], axis=1)
    rpy = (np.stack([0.05 * np.sin(3 * t), 0.04 * np.cos(2 * t), 0.6 * t], axis=1)
           if payload.rigid else np.zeros((k, 3)))
    ends = position[:, None, :] + np.einsum("kij,nj->kni", [_rotation(a) for a in rpy],
                                            attachments)
    outward = np.array([[np.cos(2 * np.pi * i / n), np.sin(2 * np.pi * i / n), -1.5]
                        for i in range(n)])
    vehicles = ends + outward
    euler = np.zeros((k, n, 3))
    euler[:, :, 0] = 0.1 * np.sin(t)[:, None]
    slack = np.zeros((k, n))
    slack[k // 3: k // 2, 0] = 1.0
    tension = 8.0 + np.sin(t)[:, None] + np.arange(n)[None, :] - 8.0 * slack
    inputs = np.zeros((k, n, 3))
    inputs[:, :, 2] = -15.0 - tension
    reference = np.column_stack([0.4 * t, 0 * t, -2.0 - 0.2 * t, 0.6 * t])
    return TeamRecord(t, position, rpy, vehicles, euler, ends, tension, slack, inputs, reference,
                      np.zeros((k, 3)), payload)


def _triangle_team(**kwargs) -> TeamRecord:
    return _team_record(TRIANGLE, triangle_corners(TRIANGLE.size), **kwargs)


def _point_team(**kwargs) -> TeamRecord:
    return _team_record(POINT, np.zeros((2, 3)), **kwargs)


def _sent_object(meshcat, path: str) -> dict:
    return msgpack.unpackb(meshcat._GetPackedObject(path))["object"]


def _sent_visible(meshcat, path: str) -> bool:
    return meshcat._GetPackedProperty(path, "visible")[-1:] == b"\xc3"  # msgpack true


def test_triangle_corners_are_where_size_says():
    corners = triangle_corners(TRIANGLE.size)
    a, b, _ = TRIANGLE.size
    np.testing.assert_allclose(np.ptp(corners, axis=0), [a, b, 0.0], atol=TOL)
    np.testing.assert_allclose(corners.mean(axis=0), 0.0, atol=TOL)  # centroid at the origin
    np.testing.assert_allclose(corners[0], [2 * a / 3, 0.0, 0.0], atol=TOL)  # along +x
    sides = np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1)
    np.testing.assert_allclose(sides, SIDE, atol=TOL)  # equilateral for a = b sqrt(3) / 2


def test_draw_frame_sends_payload_vehicles_and_cables(meshcat):
    record = _triangle_team()
    k = record.t.size // 3 + 1  # cable 1 slack, the others taut
    viz = TeamVisualizer(meshcat, VEHICLE, TRIANGLE, 3, prefix="frame")
    viz.draw_frame(record.payload_position[k], record.payload_rpy[k], record.vehicle_position[k],
                   record.vehicle_euler[k], record.attachment_position[k], record.slack[k])
    root = sent_pose(meshcat, "/frame")
    np.testing.assert_allclose(root.GetAsMatrix4(), X_WI.GetAsMatrix4(), atol=TOL)
    expected = X_WI.multiply(RigidTransform(RotationMatrix(_rotation(record.payload_rpy[k])),
                                            record.payload_position[k]))
    np.testing.assert_allclose(root.multiply(sent_pose(meshcat, "/frame/payload")).GetAsMatrix4(),
                               expected.GetAsMatrix4(), atol=TOL)
    for i in range(3):
        vehicle, end = record.vehicle_position[k, i], record.attachment_position[k, i]
        np.testing.assert_allclose(sent_pose(meshcat, f"/frame/vehicle{i + 1}").GetAsMatrix4(),
                                   quad_pose(vehicle, record.vehicle_euler[k, i]).GetAsMatrix4(),
                                   atol=TOL)
        shown = "slack_cable" if i == 0 else "cable"
        hidden = "cable" if i == 0 else "slack_cable"
        path = f"/frame/{shown}{i + 1}"
        cable, length = sent_pose(meshcat, path), sent_scale(meshcat, path)[2]
        np.testing.assert_allclose(cable.translation(), vehicle, atol=TOL)
        np.testing.assert_allclose(cable.multiply([0.0, 0.0, length]), end, atol=TOL)
        assert _sent_visible(meshcat, path)
        assert not _sent_visible(meshcat, f"/frame/{hidden}{i + 1}")
        assert meshcat.HasPath(f"/frame/vehicle{i + 1}/rotor_4")
    assert meshcat.HasPath("/frame/ground") and not meshcat.HasPath("/frame/vehicle4")


def test_each_shape_is_drawn_at_its_size(meshcat):
    size = (0.6, 0.3, 0.05)
    for shape in ("point", "bar", "box", "triangle"):
        payload = PayloadParams(kind="point" if shape == "point" else "rigid", shape=shape,
                                size=size)
        TeamVisualizer(meshcat, VEHICLE, payload, 2, prefix=shape)
        geometry = _sent_object(meshcat, f"/{shape}/payload")["geometries"][0]
        if shape == "point":
            assert geometry["type"] == "SphereGeometry" and geometry["radius"] == size[0] / 2
        elif shape == "triangle":
            data = geometry["data"]["attributes"]["position"]["array"].data
            vertices = np.frombuffer(data, dtype="<f4").reshape(-1, 3)
            corners = triangle_corners(size)
            half = [0.0, 0.0, size[2] / 2]
            np.testing.assert_allclose(vertices, np.vstack([corners - half, corners + half]),
                                       atol=1e-7)  # float32
        else:
            assert geometry["type"] == "BoxGeometry"
            assert (geometry["width"], geometry["height"], geometry["depth"]) == size


def test_overlaid_replays_record_every_frame_and_save_a_page(meshcat, tmp_path):
    long, short = _triangle_team(count=60), _triangle_team(count=30, duration=1.0, shift=1.0)
    fps = 15.0
    frames = record_team_replay(meshcat, {"nmpc": long, "lqr": short}, VEHICLE, fps=fps)
    assert frames == frame_sample_indices(long.t, fps).size == 31
    animation = meshcat.get_mutable_recording()
    assert animation.frames_per_second() == fps and animation.frame(1.0) == 15
    for name, flight in (("nmpc", long), ("lqr", short)):
        last = frame_sample_indices(flight.t, fps)[-1]  # recording also draws live
        np.testing.assert_allclose(sent_pose(meshcat, f"/{name}/payload").translation(),
                                   flight.payload_position[last], atol=TOL)
        assert meshcat.HasPath(f"/{name}/reference")
    page = save_replay_html(meshcat, tmp_path / "team.html")
    html = page.read_text(encoding="utf-8")
    assert page.stat().st_size > 100_000 and "MeshCat" in html
    assert "<script" in html and re.search(r"<script[^>]*\bsrc\s*=", html) is None
    # One record under the prefix; a point payload's team too.
    assert record_team_replay(meshcat, _point_team(count=10, duration=0.6), VEHICLE,
                              fps=fps) == 10
    assert meshcat.HasPath("/team/payload") and meshcat.HasPath("/team/cable2")


def _constant(builder: DiagramBuilder, value) -> ConstantVectorSource:
    return builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))


def _payload_state(record: TeamRecord, k: int) -> np.ndarray:
    return np.concatenate([record.payload_position[k], record.payload_rpy[k], np.zeros(6)])


def _plant_state(record: TeamRecord, k: int, i: int) -> np.ndarray:
    state = np.zeros(NUM_PLANT_STATES)
    state[PlantState.POSITION] = record.vehicle_position[k, i]
    state[PlantState.EULER] = record.vehicle_euler[k, i]
    return state


def _assert_cables_reach_the_attachments(meshcat, root: str, record: TeamRecord, k: int,
                                         slack: np.ndarray) -> None:
    for i in range(record.num_vehicles):
        path = f"{root}/{'slack_cable' if slack[i] else 'cable'}{i + 1}"
        end = sent_pose(meshcat, path).multiply([0.0, 0.0, sent_scale(meshcat, path)[2]])
        np.testing.assert_allclose(end, record.attachment_position[k, i], atol=TOL)


def test_publisher_draws_its_inputs_during_a_simulation(meshcat):
    record, k = _triangle_team(), 10
    viz = TeamVisualizer(meshcat, VEHICLE, TRIANGLE, 3, prefix="live")
    builder = DiagramBuilder()
    publisher = builder.AddSystem(
        TeamMeshcatPublisher(viz, triangle_corners(TRIANGLE.size), publish_period=0.05))
    names = [publisher.get_input_port(i).get_name() for i in range(publisher.num_input_ports())]
    assert names == ["payload_state", "vehicle1_plant_state", "vehicle2_plant_state",
                     "vehicle3_plant_state", "slack"]
    assert publisher.num_output_ports() == 0
    assert [publisher.get_input_port(i).size() for i in range(5)] == [12, 12, 12, 12, 3]
    builder.Connect(_constant(builder, _payload_state(record, k)).get_output_port(),
                    publisher.GetInputPort("payload_state"))
    for i in range(3):
        builder.Connect(_constant(builder, _plant_state(record, k, i)).get_output_port(),
                        publisher.GetInputPort(f"vehicle{i + 1}_plant_state"))
    simulator = Simulator(builder.Build())  # slack unconnected: every cable taut
    simulator.AdvanceTo(0.12)
    np.testing.assert_allclose(sent_pose(meshcat, "/live/payload").GetAsMatrix4(),
                               quad_pose(record.payload_position[k],
                                         record.payload_rpy[k]).GetAsMatrix4(), atol=TOL)
    _assert_cables_reach_the_attachments(meshcat, "/live", record, k, np.zeros(3))


def _named_outputs(builder: DiagramBuilder, outputs: dict[str, np.ndarray]) -> Selector:
    """A system whose outputs are ``outputs`` under their names (fed by a constant)."""
    params = SelectorParams
    values = np.concatenate(list(outputs.values()))
    offsets = np.cumsum([0] + [v.size for v in outputs.values()])
    selector = builder.AddSystem(Selector(params(
        inputs=[params.InputPortParams(name="all", size=values.size)],
        outputs=[params.OutputPortParams(name=name, selections=[
            params.OutputSelection(input_port_index=0, input_offset=j)
            for j in range(start, start + value.size)])
            for (name, value), start in zip(outputs.items(), offsets)])))
    builder.Connect(_constant(builder, values).get_output_port(), selector.get_input_port())
    return selector


def test_live_view_wires_the_payload_and_the_plants(meshcat):
    record, k = _point_team(), 25  # cable 1 slack at k
    builder = DiagramBuilder()
    payload_block = _named_outputs(builder, {"payload_state": _payload_state(record, k),
                                             "slack": record.slack[k]})
    plants = [_named_outputs(builder, {"plant_state": _plant_state(record, k, i)})
              for i in range(2)]
    publisher = add_team_live_view(builder, meshcat, VEHICLE, POINT, np.zeros((2, 3)),
                                   record.reference[:, :3], payload_block, plants)
    assert publisher.get_name() == "meshcat"
    Simulator(builder.Build()).AdvanceTo(0.04)
    assert record.slack[k, 0] == 1.0 and meshcat.HasPath("/team/reference")
    assert _sent_visible(meshcat, "/team/slack_cable1") and not _sent_visible(
        meshcat, "/team/cable1")
    _assert_cables_reach_the_attachments(meshcat, "/team", record, k, record.slack[k])


def _assert_drawn_png(path, width_in: float, height_in: float) -> None:
    pixels = image.imread(path)[:, :, :3]
    assert pixels.shape[:2] == (round(height_in * DPI), round(width_in * DPI))
    # A figure with axes, lines and text is far from uniform; a blank canvas has std 0.
    assert pixels.std() > 0.05 and np.mean(pixels < 0.5) > 0.005
    assert path.stat().st_size > 30_000


def test_time_histories_draw_every_cable_of_every_controller(tmp_path):
    records = {"nmpc": _triangle_team(), "lqr": _triangle_team(shift=0.3)}
    fig = team_time_histories_figure(records, min_vehicle_distance=1.2)
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == ["Payload x (north)", "Payload roll", "Payload y (east)", "Payload pitch",
                      "Payload altitude", "Payload yaw", "Cable tensions", "Thrust commands",
                      "Least distance between two vehicles' centres"]
    tension = fig.axes[titles.index("Cable tensions")]
    assert len(tension.get_lines()) == 2 * 3  # one per cable and controller
    assert {line.get_linestyle() for line in tension.get_lines()} == {"-", "-."}
    distance = fig.axes[-1]
    np.testing.assert_allclose(distance.get_lines()[0].get_ydata(),
                               least_vehicle_distance(records["nmpc"].vehicle_position))
    _assert_drawn_png(plot_team_time_histories(records, tmp_path / "team.png"), 12.0, 15.0)
    # Point payloads only: no attitude panels, a shorter figure.
    point = {"nmpc": _point_team()}
    assert len(team_time_histories_figure(point).axes) == 6
    _assert_drawn_png(plot_team_time_histories(point, tmp_path / "point.png"), 12.0, 9.8)


def test_paths_show_payload_reference_and_each_vehicle(tmp_path):
    records = {"nmpc": _triangle_team(), "lqr": _triangle_team(shift=0.3)}
    _assert_drawn_png(plot_team_paths(records, tmp_path / "paths.png"), 14.0, 6.5)


def test_least_vehicle_distance_is_the_closest_pair():
    positions = np.array([[[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 4.0, 0.0]],
                          [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.5, 0.0]]])
    np.testing.assert_allclose(least_vehicle_distance(positions), [3.0, 0.5])
    with pytest.raises(ParameterError, match="1 vehicle"):
        least_vehicle_distance(positions[:, :1])


def test_bad_input_is_rejected(meshcat, tmp_path):
    with pytest.raises(ParameterError, match=r"TeamVisualizer\.prefix = 'a/b'"):
        TeamVisualizer(meshcat, VEHICLE, POINT, 2, prefix="a/b")
    with pytest.raises(ParameterError, match=r"num_vehicles = 0 .*integer >= 1"):
        TeamVisualizer(meshcat, VEHICLE, POINT, 0)
    viz = TeamVisualizer(meshcat, VEHICLE, POINT, 2, prefix="bad")
    with pytest.raises(ParameterError, match=r"vehicle_positions has shape \(3, 3\)"):
        viz.draw_frame(np.zeros(3), np.zeros(3), np.zeros((3, 3)), np.zeros((2, 3)),
                       np.zeros((2, 3)), np.zeros(2))
    with pytest.raises(ParameterError, match=r"attachments has shape \(3, 3\).*\(2, 3\)"):
        TeamMeshcatPublisher(viz, np.zeros((3, 3)))
    with pytest.raises(ParameterError, match=r"publish_period = 0 "):
        TeamMeshcatPublisher(viz, np.zeros((2, 3)), publish_period=0)
    with pytest.raises(ParameterError, match="empty mapping"):
        record_team_replay(meshcat, {}, VEHICLE)
    with pytest.raises(ParameterError, match=r"reference_path has 1 point"):
        record_team_replay(meshcat, _point_team(count=5), VEHICLE, reference_path=np.zeros((1, 3)))
    with pytest.raises(ParameterError, match="records is invalid"):
        plot_team_paths({}, tmp_path / "empty.png")
