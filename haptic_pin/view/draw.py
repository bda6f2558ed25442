"""Drawing a :class:`~haptic_pin.view.scene.ViewScene`: one self-contained HTML page, by meshcat.

meshcat is the three.js viewer that Pinocchio's ``MeshcatVisualizer`` drives: the URDF's visual
geometry is loaded by that visualizer (boxes, cylinders, spheres, meshes), the rest (generated
links, joints and their axes, the tool frame, the workspace, the environment, the force arrows)
with meshcat's own geometry, and the motion is a meshcat animation (three.js keyframe tracks: the
viewer's Animations panel plays, pauses, resets and scrubs it, and interpolates between frames).

No meshcat server is started: the commands meshcat's Python API lowers are kept in memory by a
window object (:class:`_CommandWindow`) and written, after meshcat's viewer script, into one
HTML page that applies them in order when it opens (:mod:`haptic_pin.view.page`). The page
loads nothing (no network, no server): open the file, or serve it
(:func:`haptic_pin.view.server.serve`, re-exported here). This module draws only; it computes no
placement (they all come from the scene; the camera and the meshes: :mod:`haptic_pin.view.geometry`).

Frames: the scene's WORLD is meshcat's world (z up).
"""

from __future__ import annotations

import numpy as np

from .geometry import camera_placement, quaternions_xyzw, rotation_from_to, rotation_y_to, rotation_z_to, tube_mesh
from .page import page_document
from .scene import ViewScene
from .server import serve

__all__ = ["COLORS", "page_html", "serve"]

COLORS = {
    "link": 0x55606E,
    "joint": 0x303030,
    "revolute_axis": 0xDD8452,
    "prismatic_axis": 0x8172B3,
    "closure": 0xE6B800,
    "tool_x": 0xD62728,
    "tool_y": 0x2CA02C,
    "tool_z": 0x1F77B4,
    "workspace": 0x6F6F6F,
    "environment": 0xE377C2,
    "wall": 0x8C8C8C,
    "force_desired": 0x2CA02C,
    "force_rendered": 0xFF7F0E,
    "saturated": 0xD62728,
    "trail": 0x7F7F7F,
}
"""The colours of the drawn elements (0xRRGGBB)."""

BACKGROUND = ([0.97, 0.97, 0.98], [0.86, 0.89, 0.93])
"""Top and bottom colours of the page's background gradient (RGB in [0, 1])."""

_ROOT = "haptic"  # the scene's node under meshcat's root
_PINOCCHIO_DEFAULT_COLOR = (0.9, 0.9, 0.9, 1.0)  # pinocchio.buildGeomFromUrdf's colour of a visual without material


class _CommandWindow:
    """A meshcat window that keeps each command (as meshcat lowers it, msgpack-packed) instead
    of sending it to a server: what the page replays. Packed by msgpack's compiled packer (the
    same bytes as meshcat's pure-Python one, ~50x faster on an animation's keyframes); meshcat's
    packed arrays (``umsgpack.Ext``) become msgpack extension types of the same code."""

    def __init__(self):
        self.commands: list[bytes] = []

    def send(self, command) -> None:
        import msgpack

        self.commands.append(msgpack.packb(command.lower(), default=_msgpack_default))


def _msgpack_default(obj):
    import msgpack
    import umsgpack

    if isinstance(obj, umsgpack.Ext):
        return msgpack.ExtType(obj.type, obj.data)
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"cannot pack a {type(obj).__name__} into a meshcat command")


def page_html(scene: ViewScene, *, play: bool = True) -> str:
    """The self-contained page of a scene.

    Args:
        scene: what to draw.
        play: start the animation when the page opens (a scene of more than one frame).

    Returns:
        the HTML text (meshcat's viewer script inline, then the scene's commands).
    """
    import meshcat

    window = _CommandWindow()
    vis = meshcat.Visualizer(window=window)
    _Drawing(scene, vis).draw(play)
    return page_document(scene, window.commands)


class _Drawing:
    """The meshcat nodes of one scene (paths under ``haptic/``)."""

    def __init__(self, scene: ViewScene, vis):
        self.scene = scene
        self.vis = vis
        self.size = scene.length_scale
        self.tracks: dict[str, dict[str, tuple[str, list]]] = {}  # path -> property -> (jstype, values)

    # ------------------------------------------------------------ materials and shapes
    @staticmethod
    def material(color: int, opacity: float = 1.0):
        import meshcat.geometry as mg

        return mg.MeshLambertMaterial(color=color, opacity=opacity)

    def node(self, path: str):
        return self.vis[f"{_ROOT}/{path}" if path else _ROOT]

    def cylinder_between(self, path: str, start, end, radius: float, color: int, opacity: float = 1.0) -> None:
        """A cylinder from ``start`` to ``end`` in its parent node's frame."""
        import meshcat.geometry as mg

        start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
        length = float(np.linalg.norm(end - start))
        node = self.node(path)
        node.set_object(mg.Cylinder(length, radius), self.material(color, opacity))
        placement = np.eye(4)
        placement[:3, :3] = rotation_y_to((end - start) / length)
        placement[:3, 3] = 0.5 * (start + end)
        node.set_transform(placement)

    def tube(self, path: str, points, radius: float, color: int, opacity: float = 1.0) -> None:
        """A tube along a polyline (P, 3) in WORLD."""
        import meshcat.geometry as mg

        vertices, faces = tube_mesh(np.asarray(points, dtype=float), radius)
        if len(faces):
            self.node(path).set_object(mg.TriangularMeshGeometry(vertices, faces), self.material(color, opacity))

    def animate(self, path: str, placements) -> None:
        """Place a node at its first placement; with several frames, keep its position and
        quaternion tracks (placements (K, 4, 4) in its parent's frame)."""
        placements = np.asarray(placements, dtype=float)
        self.node(path).set_transform(placements[0])
        if len(placements) > 1:
            tracks = self.tracks.setdefault(path, {})
            tracks["position"] = ("vector3", placements[:, :3, 3].tolist())
            tracks["quaternion"] = ("quaternion", quaternions_xyzw(placements[:, :3, :3]).tolist())

    def animate_local(self, path: str, positions, scales) -> None:
        """A node's position and scale in its parent's frame per frame ((K, 3) each, no
        rotation), set at the first frame, tracked with several."""
        positions, scales = np.asarray(positions, dtype=float), np.asarray(scales, dtype=float)
        first = np.diag(np.append(scales[0], 1.0))
        first[:3, 3] = positions[0]
        self.node(path).set_transform(first)
        if len(positions) > 1:
            tracks = self.tracks.setdefault(path, {})
            tracks["position"] = ("vector3", positions.tolist())
            tracks["scale"] = ("vector3", scales.tolist())

    def animate_visible(self, path: str, visible) -> None:
        """Whether a node shows, per frame (K,), set at the first frame, tracked with several."""
        visible = [bool(v) for v in visible]
        self.node(path).set_property("visible", visible[0])
        if len(visible) > 1:
            self.tracks.setdefault(path, {})["visible"] = ("boolean", visible)

    # ------------------------------------------------------------ the scene
    def draw(self, play: bool) -> None:
        self.setup()
        self.draw_urdf_visuals()
        self.draw_joints()
        self.draw_tool()
        self.draw_closures()
        self.draw_workspace()
        self.draw_environment()
        self.draw_forces()
        self.draw_saturation()
        self.finish_animation(play)

    def setup(self) -> None:
        vis = self.vis
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        vis["/Background"].set_property("top_color", BACKGROUND[0])
        vis["/Background"].set_property("bottom_color", BACKGROUND[1])
        # the scene under one node, turned so that the mechanism's up (-gravity) is the view's up
        # and moved so that the point the camera looks at is meshcat's origin (where the orbit
        # controls turn about, and which three.js's lookAt of the camera aims at)
        target, offset = camera_placement(self.scene)
        display = np.eye(4)
        display[:3, :3] = rotation_from_to(self.scene.up, [0.0, 0.0, 1.0])
        display[:3, 3] = -display[:3, :3] @ target
        self.node("").set_transform(display)
        offset = display[:3, :3] @ offset
        # the camera's node is turned to three.js's y-up: (x, y, z) of the view is (x, z, -y) there
        vis["/Cameras/default/rotated/<object>"].set_property("position", [offset[0], offset[2], -offset[1]])
        # a world triad at the base
        for axis, color in zip(np.eye(3), (COLORS["tool_x"], COLORS["tool_y"], COLORS["tool_z"])):
            self.cylinder_between(f"world/axis_{'xyz'[int(np.argmax(axis))]}", np.zeros(3), 0.15 * self.size * axis,
                                  0.006 * self.size, color, 0.5)

    def draw_urdf_visuals(self) -> None:
        scene = self.scene
        if scene.visual_model is None:
            return
        import pinocchio as pin
        from pinocchio.visualize import MeshcatVisualizer

        visualizer = MeshcatVisualizer(pin.Model(), None, scene.visual_model)
        visualizer.initViewer(viewer=self.vis)
        default = [np.allclose(g.meshColor, _PINOCCHIO_DEFAULT_COLOR) for g in scene.visual_model.geometryObjects]
        color = [((COLORS["link"] >> s) & 0xFF) / 255.0 for s in (16, 8, 0)] + [1.0]
        # (a URDF's own materials kept; visuals without one in the generated links' colour)
        visualizer.loadViewerModel(rootNodeName=f"{_ROOT}/urdf", visual_color=color if all(default) else None)
        for n, geometry in enumerate(scene.visual_model.geometryObjects):
            scale = np.diag(np.append(np.asarray(geometry.meshScale, dtype=float), 1.0))
            self.animate(f"urdf/visuals/{geometry.name}", scene.visual_placements[:, n] @ scale)

    def draw_joints(self) -> None:
        import meshcat.geometry as mg

        scene, size = self.scene, self.size
        for n, name in enumerate(scene.joint_names):
            path = f"joints/{_safe(name)}"
            self.node(f"{path}/sphere").set_object(mg.Sphere(0.022 * size), self.material(COLORS["joint"]))
            kind = scene.joint_kinds[n]
            if kind != "other":
                axis = scene.joint_axes[n] * 0.09 * size
                color = COLORS["revolute_axis" if kind == "revolute" else "prismatic_axis"]
                self.cylinder_between(f"{path}/axis", -axis, axis, 0.006 * size, color)
            self.animate(path, scene.joint_placements[:, n])
        for k, segment in enumerate(scene.segments):
            parent = "world" if segment.joint < 0 else f"joints/{_safe(scene.joint_names[segment.joint])}"
            self.cylinder_between(f"{parent}/link_{k}", segment.start, segment.end, 0.012 * size, COLORS["link"])

    def draw_tool(self) -> None:
        scene, size = self.scene, self.size
        for axis, key in zip(np.eye(3), ("tool_x", "tool_y", "tool_z")):
            self.cylinder_between(f"tool/{key[-1]}", np.zeros(3), 0.25 * size * axis, 0.007 * size, COLORS[key])
        self.animate("tool", scene.tool_placements)
        if scene.n_frames > 1:  # the tool point's path over the session
            self.tube("trail", scene.tool_positions, 0.003 * size, COLORS["trail"], 0.8)

    def draw_closures(self) -> None:
        import meshcat.geometry as mg

        scene = self.scene
        for n in range(len(scene.loop_names)):
            path = f"closures/loop_{n}"
            self.node(f"{path}/marker").set_object(mg.Sphere(0.032 * self.size), self.material(COLORS["closure"], 0.55))
            placements = np.tile(np.eye(4), (scene.n_frames, 1, 1))
            placements[:, :3, 3] = scene.closure_points[:, n]
            self.animate(path, placements)

    def draw_workspace(self) -> None:
        for k, (start, end) in enumerate(self.scene.workspace_edges):
            self.cylinder_between(f"workspace/edge_{k}", start, end, 0.002 * self.size, COLORS["workspace"], 0.8)

    def draw_environment(self) -> None:
        import meshcat.geometry as mg

        shape, size = self.scene.environment, self.size
        if shape is None:
            return
        if shape.kind == "path":
            self.tube("environment/path", shape.points, 0.008 * size, COLORS["environment"], 0.9)
        elif shape.kind == "wall":
            thickness = 0.01 * size
            node = self.node("environment/wall")
            node.set_object(mg.Box([shape.size, shape.size, thickness]), self.material(COLORS["wall"], 0.45))
            placement = np.eye(4)
            placement[:3, :3] = rotation_z_to(shape.normal)
            placement[:3, 3] = shape.centre - 0.5 * thickness * shape.normal  # its face on the plane
            node.set_transform(placement)
        elif shape.kind == "sphere":
            node = self.node("environment/sphere")
            node.set_object(mg.Sphere(shape.size), self.material(COLORS["wall"], 0.45))
            placement = np.eye(4)
            placement[:3, 3] = shape.centre
            node.set_transform(placement)

    def draw_forces(self) -> None:
        """The desired force wide and translucent, the rendered one inside it, opaque: where
        the device is transparent the two coincide and both show."""
        scene = self.scene
        for key, forces, width, opacity in (("force_desired", scene.force_desired, 1.8, 0.45),
                                             ("force_rendered", scene.force_rendered, 1.0, 1.0)):
            if forces is not None:
                self.arrow(f"forces/{key}", scene.tool_positions, forces * scene.force_scale, COLORS[key],
                           0.01 * width * self.size, opacity)

    def arrow(self, path: str, origins, vectors, color: int, radius: float, opacity: float = 1.0) -> None:
        """An arrow per frame from ``origins`` (K, 3) along ``vectors`` (K, 3) [m] in WORLD: a
        group turned from +y to the vector, a shaft of unit height scaled to the length less the
        head, and a head (shrunk for an arrow shorter than it)."""
        import meshcat.geometry as mg

        head = 0.04 * self.size
        lengths = np.linalg.norm(vectors, axis=1)
        placements = np.tile(np.eye(4), (len(origins), 1, 1))
        placements[:, :3, 3] = origins
        for k, (vector, length) in enumerate(zip(vectors, lengths)):
            if length > 1e-12:
                placements[k, :3, :3] = rotation_y_to(vector / length)
        shaft = np.maximum(lengths - head, 1e-9)
        head_scale = np.clip(lengths / head, 1e-9, 1.0)
        self.node(f"{path}/shaft").set_object(mg.Cylinder(1.0, radius), self.material(color, opacity))
        self.node(f"{path}/head").set_object(mg.Cylinder(head, 0.0, 0.0, 2.0 * radius), self.material(color, opacity))
        self.animate(path, placements)
        zeros, ones = np.zeros_like(shaft), np.ones_like(shaft)
        self.animate_local(f"{path}/shaft", np.column_stack((zeros, 0.5 * shaft, zeros)),
                           np.column_stack((ones, shaft, ones)))
        self.animate_local(f"{path}/head", np.column_stack((zeros, shaft + 0.5 * head * head_scale, zeros)),
                           np.repeat(head_scale[:, None], 3, axis=1))

    def draw_saturation(self) -> None:
        import meshcat.geometry as mg

        scene = self.scene
        if scene.saturated is None:
            return
        self.node("saturated/marker").set_object(mg.Sphere(0.04 * self.size), self.material(COLORS["saturated"], 0.5))
        placements = np.tile(np.eye(4), (scene.n_frames, 1, 1))
        placements[:, :3, 3] = scene.tool_positions
        self.animate("saturated", placements)
        self.animate_visible("saturated/marker", scene.saturated)
        if scene.saturated.any():  # the frames that saturated, marked along the trail
            points = scene.tool_positions[scene.saturated].T.astype(np.float32)
            red = np.tile(np.array([[0.84], [0.15], [0.16]], dtype=np.float32), (1, points.shape[1]))
            self.node("saturated_samples").set_object(
                mg.Points(mg.PointsGeometry(points, red), mg.PointsMaterial(size=0.012 * self.size)))

    def finish_animation(self, play: bool) -> None:
        if not self.tracks:
            return
        import meshcat.animation as ma

        times = self.scene.time.tolist()
        clips = {}
        for path, tracks in self.tracks.items():
            clip = ma.AnimationClip(fps=1, name="default")  # frames in seconds of session time
            for name, (jstype, values) in tracks.items():
                clip.tracks[name] = ma.AnimationTrack(name, jstype, list(times), values)
            clips[self.node(path).path] = clip
        self.vis.set_animation(ma.Animation(clips=clips), play=play, repetitions=1)


def _safe(name: str) -> str:
    """A node name without meshcat's path separator."""
    return name.replace("/", "_") or "_"


