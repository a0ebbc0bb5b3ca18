"""Interactive 3-D viewer of a scene and its planned trajectories (plotly, offline HTML).

One self-contained ``.html`` file (plotly.js inlined, no network) shows the UR5 drawn from
its visual meshes (example-robot-data's ``.dae`` files, simplified by vertex clustering to
``viewer.mesh_cell``), the F/T sensor + plate, the human (and extra) capsules, the table, the
goal frame and the EE path of every method given. A method menu, a time slider and a play
button animate the selected trajectory at its real Δt (``jerk.dt``); the robot's fitted
collision capsules can be toggled on from the legend. ``#t=<frame>&method=<index>`` in the
address opens a given moment. The page sets ``data-frames`` (waypoints of the shown method),
``data-methods`` and ``data-ready`` on ``<body>`` once drawn (what the browser test reads).

Posing happens in the page: the meshes are stored once in their joint frames and each frame
carries only the 7 joint transforms, so a file stays small (about 5 MB, plotly.js included)
whatever the horizon and the number of methods.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from hatraj.core.config import ViewerConfig
from hatraj.core.io import write_text_atomic
from hatraj.data.scene import Scene
from hatraj.robot.collision import CollisionModel
from hatraj.robot.geometry import capsule_mesh, cluster_vertices
from hatraj.robot.kinematics import forward_kinematics
from hatraj.robot.ur5 import DOF

__all__ = ["COLORS", "RobotDrawing", "robot_drawing", "viewer_html", "write_viewer"]

COLORS = {
    "robot": "#3f6fb5",
    "tool": "#2b2b2b",
    "human": "#e8893a",
    "torso": "#d9a066",
    "extra": "#8e44ad",
    "table": "#b0b0b0",
    "path": "#1d3c8f",
    "capsules": "#27ae60",
}
_HUMAN_PARTS = {"torso": "torso", "upper_arm": "human", "forearm": "human"}
_JS = Path(__file__).with_name("viewer.js")


@dataclasses.dataclass(frozen=True)
class RobotDrawing:
    """The robot's drawable surface in joint frames: ``vertices [V, 3]`` m, ``body [V]``
    (joint frame 0..6 each vertex is attached to), ``triangles [F, 3]``, and ``tool [V]``
    (True for the F/T sensor + plate)."""

    vertices: np.ndarray
    body: np.ndarray
    triangles: np.ndarray
    tool: np.ndarray


def _cylinder_mesh(radius: float, length: float, segments: int) -> tuple[np.ndarray, ...]:
    """A closed triangle mesh of the cylinder of ``radius`` and ``length`` along +z from the
    origin (m): ``segments`` facets around, both faces with a centre vertex."""
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([radius * np.cos(phi), radius * np.sin(phi)], 1)
    verts = np.concatenate(
        [
            np.c_[ring, np.zeros(segments)],
            np.c_[ring, np.full(segments, length)],
            [[0.0, 0.0, 0.0], [0.0, 0.0, length]],
        ]
    )
    n = segments
    j = np.arange(n)
    k = (j + 1) % n
    side = np.concatenate([np.stack([j, k, j + n], 1), np.stack([k, k + n, j + n], 1)])
    faces = np.concatenate(
        [
            side,
            np.stack([np.full(n, 2 * n), k, j], 1),
            np.stack([np.full(n, 2 * n + 1), j + n, k + n], 1),
        ]
    )
    return verts, faces


def robot_drawing(collision: CollisionModel, cfg: ViewerConfig) -> RobotDrawing:
    """Visual meshes of every link (simplified) plus the tool cylinder, merged."""
    verts, bodies, tris, tool = [], [], [], []
    n = 0

    def add(v: np.ndarray, f: np.ndarray, joint: int, is_tool: bool) -> None:
        nonlocal n
        verts.append(v)
        bodies.append(np.full(len(v), joint, dtype=np.int64))
        tris.append(f + n)
        tool.append(np.full(len(v), is_tool))
        n += len(v)

    for _, joint, v, f in collision.robot.visual_meshes:
        add(*cluster_vertices(v, f, cfg.mesh_cell), joint, False)
    robot = collision.robot  # the F/T sensor + plate as it is: a cylinder on tool0
    tool0 = robot.model.frames[robot.model.getFrameId("tool0")]
    R, p = tool0.placement.rotation, tool0.placement.translation
    v, f = _cylinder_mesh(robot.cfg.tool_radius, robot.cfg.tool_length, cfg.capsule_segments)
    add(v @ R.T + p, f, int(tool0.parentJoint), True)
    return RobotDrawing(
        np.concatenate(verts), np.concatenate(bodies), np.concatenate(tris), np.concatenate(tool)
    )


def _check_plan(label: str, traj: object) -> np.ndarray:
    q = np.asarray(traj, dtype=float)
    if q.ndim != 2 or q.shape[1] != DOF or len(q) < 1:
        raise ValueError(f"trajectory of {label!r} must have shape [T, {DOF}], got {q.shape}")
    if not np.isfinite(q).all():
        raise ValueError(f"trajectory of {label!r} has non-finite values")
    return q


def _mesh_trace(v: np.ndarray, f: np.ndarray, color: str, name: str, **kw):
    import plotly.graph_objects as go

    return go.Mesh3d(
        x=v[:, 0],
        y=v[:, 1],
        z=v[:, 2],
        i=f[:, 0],
        j=f[:, 1],
        k=f[:, 2],
        color=color,
        name=name,
        showlegend=True,
        hoverinfo="name",
        lighting={"ambient": 0.65, "diffuse": 0.5, "specular": 0.05, "roughness": 0.9},
        **kw,
    )


def _posed(drawing: RobotDrawing, rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Vertices in the world for joint frames ``rot [7, 3, 3]``, ``pos [7, 3]``."""
    R, p = rot[drawing.body], pos[drawing.body]
    return np.einsum("vij,vj->vi", R, drawing.vertices) + p


def viewer_html(
    collision: CollisionModel,
    scene: Scene,
    plans: Mapping[str, np.ndarray | None],
    dt: float,
    cfg: ViewerConfig,
    title: str | None = None,
) -> str:
    """The viewer page of ``scene`` with one selectable entry per method of ``plans``
    (label -> trajectory ``[T, 6]`` rad, or None when the method found none; the robot then
    stands at ``q_start``). ``dt``: s between waypoints. Raises ValueError on a bad shape."""
    import plotly.graph_objects as go

    if dt <= 0:
        raise ValueError(f"dt must be > 0 s, got {dt}")
    solved = {k: _check_plan(k, v) for k, v in plans.items() if v is not None}
    failed = [k for k, v in plans.items() if v is None]
    if not solved:
        solved = {"start (no plan)": np.asarray(scene.q_start, dtype=float)[None]}
    chain = collision.chain
    drawing = robot_drawing(collision, cfg)
    caps = collision.caps
    methods = []
    for label, q in solved.items():
        fk = forward_kinematics(chain, q)
        tf = np.concatenate([fk.joint_rot, fk.joint_pos[..., None]], axis=-1)  # [T, 7, 3, 4]
        methods.append(
            {
                "label": label,
                "transforms": np.round(tf.reshape(len(q), -1, 12), 5).tolist(),
                "ee": np.round(fk.ee_pos, 5).tolist(),
            }
        )
    fk0 = forward_kinematics(chain, next(iter(solved.values()))[:1])
    traces = []
    v0 = _posed(drawing, fk0.joint_rot[0], fk0.joint_pos[0])
    body_mask = ~drawing.tool[drawing.triangles[:, 0]]
    # the robot: one trace for the links, one for the tool (both posed by the page)
    traces.append(_mesh_trace(v0, drawing.triangles[body_mask], COLORS["robot"], "UR5"))
    traces.append(
        _mesh_trace(v0, drawing.triangles[~body_mask], COLORS["tool"], "F/T sensor + plate")
    )
    traces.append(
        go.Scatter3d(
            x=[],
            y=[],
            z=[],
            mode="lines",
            line={"color": COLORS["capsules"], "width": 12},
            opacity=0.5,
            name="robot collision capsules",
            visible="legendonly",
        )
    )
    traces.append(
        go.Scatter3d(
            x=[methods[0]["ee"][0][0]],
            y=[methods[0]["ee"][0][1]],
            z=[methods[0]["ee"][0][2]],
            mode="markers",
            marker={"size": 5, "color": COLORS["path"]},
            name="EE now",
        )
    )
    path_traces = []
    for i, m in enumerate(methods):
        ee = np.asarray(m["ee"])
        path_traces.append(len(traces))
        traces.append(
            go.Scatter3d(
                x=ee[:, 0],
                y=ee[:, 1],
                z=ee[:, 2],
                mode="lines",
                line={"color": COLORS["path"], "width": 5},
                name=f"EE path: {m['label']}",
                visible=i == 0,
            )
        )
    human_traces = []
    for name, c in zip(scene.capsule_names, scene.capsules):
        v, f = capsule_mesh(c[:3], c[3:6], float(c[6]), cfg.capsule_segments)
        color = COLORS[_HUMAN_PARTS.get(name, "extra")]
        human_traces.append(len(traces))
        traces.append(_mesh_trace(v, f, color, f"human: {name}" if name in _HUMAN_PARTS else name))
    human = None
    if scene.human_motion is not None:  # keyframe meshes, interpolated by the page
        hm = scene.human_motion
        human = {
            "t": hm.t.tolist(),
            "vertices": [
                [
                    np.round(
                        capsule_mesh(c[:3], c[3:6], float(c[6]), cfg.capsule_segments)[0], 4
                    ).tolist()
                    for c in frame
                ]
                for frame in hm.capsules
            ],
            "traces": human_traces,
        }
    final = scene.at(scene.end_time)  # the goal at the handover (a static scene: its goal)
    gp, gR = np.asarray(final.goal_position), np.asarray(final.goal_rotation)
    for axis, color in enumerate(("#e74c3c", "#2ecc71", "#3498db")):
        end = gp + 0.08 * gR[:, axis]
        traces.append(
            go.Scatter3d(
                x=[gp[0], end[0]],
                y=[gp[1], end[1]],
                z=[gp[2], end[2]],
                mode="lines",
                line={"color": color, "width": 6},
                name="goal frame" if axis == 0 else None,
                showlegend=axis == 0,
                legendgroup="goal",
            )
        )
    t = np.array([[-0.5, -0.9, 0.0], [1.2, -0.9, 0.0], [1.2, 0.9, 0.0], [-0.5, 0.9, 0.0]])
    traces.append(
        _mesh_trace(t, np.array([[0, 1, 2], [0, 2, 3]]), COLORS["table"], "table", opacity=0.35)
    )
    heading = title or f"scene {scene.scene_id}"
    if failed:
        heading += f" — no plan: {', '.join(failed)}"
    fig = go.Figure(traces)
    fig.update_layout(
        title={"text": heading, "font": {"size": 14}},
        scene={
            "aspectmode": "data",
            "xaxis": {"title": "x (m)"},
            "yaxis": {"title": "y (m)"},
            "zaxis": {"title": "z (m)"},
            "camera": {"eye": {"x": 1.3, "y": -1.5, "z": 0.9}},
        },
        margin={"l": 0, "r": 0, "t": 40, "b": 0},
        legend={"x": 0.01, "y": 0.98},
        uirevision="keep",  # restyles keep the user's camera
    )
    data = {
        "dt": dt,
        "methods": methods,
        "robot": {
            "vertices": np.round(drawing.vertices, 5).reshape(-1).tolist(),
            "body": drawing.body.tolist(),
        },
        "capsules": {
            "joint": caps.joint.tolist(),
            "p1": np.round(caps.p1, 5).tolist(),
            "p2": np.round(caps.p2, 5).tolist(),
        },
        "traces": {"robot": [0, 1], "capsules": 2, "ee": 3, "paths": path_traces},
        "human": human,
    }
    options = "".join(
        f'<option value="{i}">{_escape(m["label"])}</option>' for i, m in enumerate(methods)
    )
    plot = fig.to_html(
        full_html=False,
        include_plotlyjs=True,
        div_id="hatraj-plot",
        default_height="88vh",
        post_script=_JS.read_text(),
    )
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    return (
        "<!DOCTYPE html>\n<html><head><meta charset='utf-8'>"
        f"<title>hatraj — {_escape(heading)}</title>"
        "<style>body{font-family:sans-serif;margin:6px}#hatraj-controls{display:flex;"
        "gap:12px;align-items:center}#hatraj-t{flex:1}</style></head><body>"
        "<div id='hatraj-controls'><label>method <select id='hatraj-method'>"
        f"{options}</select></label><button id='hatraj-play'>play</button>"
        "<input id='hatraj-t' type='range' min='0' max='0' value='0' step='1'>"
        "<span id='hatraj-time'></span></div>"
        f"<script type='application/json' id='hatraj-data'>{payload}</script>"
        f"{plot}</body></html>\n"
    )


def _escape(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace("'", "&#39;")


def write_viewer(html: str, path: str | Path) -> Path:
    """Write ``html`` to ``path`` atomically (a temp file renamed: nothing half-written)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(html, path)
    return path
