"""A :class:`~semx.scenes.layout.RoomLayout` built in one pybullet client, and its camera.

One :class:`BulletWorld` owns one ``DIRECT`` client for its whole life. Switching rooms calls
``resetSimulation`` on that client and rebuilds; textures are cached by path per client and
reloaded only after a reset, so thousands of episodes in one process neither add clients nor
grow memory (see ``benchmarks/env_step.py``).

Rendering is one ``getCameraImage`` call per frame; everything else is vectorised NumPy on the
buffers it returns (no per-pixel Python).
"""

from __future__ import annotations

import functools
import itertools
import math
from typing import Any, Sequence

import cv2
import numpy as np

from semx.errors import SemxError
from semx.protocols import CameraIntrinsics, Frame, Pose, VisibleObject
from semx.scenes import assets, meshfiles, rendering
from semx.scenes.layout import Placed, RoomLayout
from semx.scenes.models import Part, parts

WALL_TILE_M = 1.2  # one texture repeat per this many metres on walls
FLOOR_TILE_M = 1.0
CEILING_TILE_M = 1.2


#: the room's shell (floor, ceiling, walls) is built of quads at most this many metres on a side
SHELL_QUAD_M = 1.0

#: under EGL, a client is replaced by a fresh one after this many room builds: the plugin keeps
#: every texture it was given until its client disconnects (about 12 MiB per room), so a long
#: run that switches rooms would otherwise grow without end (benchmarks/env_step.py's soak)
EGL_BUILDS_PER_CLIENT = 8

#: TinyRenderer's light: ``ambient + diffuse·max(0, n·l)`` times the texel. pybullet's EGL
#: plugin ignores these coefficients and shades ``0.75 + 0.25·(n·l)`` (its shader, shadows
#: off), so these are chosen to bring TinyRenderer's shading near EGL's and the keypoints the
#: geometric reward counts with it: fitted on ten rooms outside the parity test's (ORB counts
#: within 15 % on 92 % of frames, against 78 % with the earlier 0.55 / 0.55 / 0.02 specular)
TINY_AMBIENT = 0.7
TINY_DIFFUSE = 0.3


def _cuts(a: float, b: float, step: float) -> list[float]:
    """``a``, ``b`` and evenly spaced cuts between them, no piece longer than ``step``.

    TinyRenderer tests every pixel of a triangle's screen bounding box, and a large triangle that
    reaches behind the camera spans the whole screen; metre-sized quads keep those boxes tight
    (the image is the same: texture coordinates run on across the cuts)."""
    n = max(1, math.ceil((b - a) / step - 1e-9))
    return [a + (b - a) * i / n for i in range(n + 1)]


#: vertices, indices, uvs, normals of one mesh
Mesh = tuple[list[list[float]], list[int], list[list[float]], list[list[float]]]


# pybullet's createVisualShape keeps a reference to every vertex, uv and normal list it is given
# and never lets go, even after resetSimulation (tracemalloc shows the lists of every build
# alive), so a shell rebuilt from new lists at every room switch grows the process without end.
# Built once per shell geometry and handed over again at every build, the same lists are all
# that is ever held: the memory is bounded by the number of distinct rooms
# (benchmarks/env_step.py's soak).
@functools.cache
def surface_mesh(rects: tuple[tuple[float, float, float, float], ...], z: float, up: bool, tile: float,
                 quad: float) -> Mesh:
    """The floor (``up``) or ceiling at height ``z`` over ``rects``, in quads at most ``quad`` on
    a side, with one texture repeat per ``tile`` metres."""
    verts: list[list[float]] = []
    uvs: list[list[float]] = []
    normals: list[list[float]] = []
    idx: list[int] = []
    for rx0, ry0, rx1, ry1 in rects:
        for x0, x1 in itertools.pairwise(_cuts(rx0, rx1, quad)):
            for y0, y1 in itertools.pairwise(_cuts(ry0, ry1, quad)):
                b = len(verts)
                verts += [[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]]
                uvs += [[x0 / tile, y0 / tile], [x1 / tile, y0 / tile], [x1 / tile, y1 / tile], [x0 / tile, y1 / tile]]
                normals += [[0, 0, 1 if up else -1]] * 4
                idx += [b, b + 1, b + 2, b, b + 2, b + 3] if up else [b, b + 2, b + 1, b, b + 3, b + 2]
    return verts, idx, uvs, normals


@functools.cache
def walls_mesh(walls: tuple[tuple[tuple[float, float], tuple[float, float], tuple[float, float]], ...],
               height: float, quad: float) -> Mesh:
    """The walls ``(start, end, inward normal)`` up to ``height``, in quads at most ``quad`` on a
    side; the texture runs on around the room, one repeat per :data:`WALL_TILE_M`."""
    verts: list[list[float]] = []
    uvs: list[list[float]] = []
    normals: list[list[float]] = []
    idx: list[int] = []
    run = 0.0
    for (x0, y0), (x1, y1), (nx, ny) in walls:
        length = math.hypot(x1 - x0, y1 - y0)
        for s0, s1 in itertools.pairwise(_cuts(0.0, length, quad)):  # metres along the wall
            a0, a1 = s0 / length, s1 / length
            ax, ay = x0 + (x1 - x0) * a0, y0 + (y1 - y0) * a0
            bx, by = x0 + (x1 - x0) * a1, y0 + (y1 - y0) * a1
            u0, u1 = (run + s0) / WALL_TILE_M, (run + s1) / WALL_TILE_M
            for z0, z1 in itertools.pairwise(_cuts(0.0, height, quad)):
                b = len(verts)
                verts += [[ax, ay, z0], [bx, by, z0], [bx, by, z1], [ax, ay, z1]]
                v0, v1 = z0 / WALL_TILE_M, z1 / WALL_TILE_M
                uvs += [[u0, v0], [u1, v0], [u1, v1], [u0, v1]]
                normals += [[nx, ny, 0]] * 4
                idx += [b, b + 2, b + 1, b, b + 3, b + 2]
        run += length
    return verts, idx, uvs, normals


@functools.cache
def _surface_text(rects: tuple[tuple[float, float, float, float], ...], z: float, up: bool, tile: float,
                  quad: float) -> str:
    return meshfiles.obj_text(surface_mesh(rects, z, up, tile, quad))


@functools.cache
def _walls_text(walls: tuple[tuple[tuple[float, float], tuple[float, float], tuple[float, float]], ...],
                height: float, quad: float) -> str:
    return meshfiles.obj_text(walls_mesh(walls, height, quad))


def surface_obj(rects: tuple[tuple[float, float, float, float], ...], z: float, up: bool, tile: float,
                quad: float, texture: str) -> str:
    """:func:`surface_mesh` as an OBJ file with ``texture`` (for EGL, see :mod:`meshfiles`)."""
    return meshfiles.with_material(_surface_text(rects, z, up, tile, quad), texture)


def walls_obj(walls: tuple[tuple[tuple[float, float], tuple[float, float], tuple[float, float]], ...],
              height: float, quad: float, texture: str) -> str:
    """:func:`walls_mesh` as an OBJ file with ``texture`` (for EGL, see :mod:`meshfiles`)."""
    return meshfiles.with_material(_walls_text(walls, height, quad), texture)


def _path(texture: str) -> str:
    """A texture name (:func:`semx.scenes.assets.texture_path`) or file path, as a file path."""
    return texture if "/" in texture else assets.texture_path(texture)


class BulletWorld:
    """The pybullet side of a scene plugin: build a layout, render a pose."""

    #: the room's shell is built of quads at most this long on a side (see :func:`_cuts`)
    shell_quad_m: float = SHELL_QUAD_M
    #: build the furniture before the shell (see :meth:`build`)
    furniture_first: bool = True

    def __init__(self, camera: CameraIntrinsics, renderer: str = "auto"):
        p = rendering.import_pybullet()

        self.p = p
        self.camera = camera
        self.client, self.choice, self._plugin = rendering.open_client(renderer, camera.width, camera.height)
        self.renderer = self.choice.name
        self._renderer_flag = p.ER_BULLET_HARDWARE_OPENGL if self.renderer == "egl" else p.ER_TINY_RENDERER
        #: one line when ``auto`` fell back to TinyRenderer because EGL failed its self-check
        self.fallback: str | None = None
        self._builds = 0  # room builds in this client (see EGL_BUILDS_PER_CLIENT)
        #: textured surfaces come from OBJ files whose material names the texture (EGL draws
        #: no vertex-list meshes and cannot retexture reliably; see :mod:`semx.scenes.meshfiles`)
        self.mesh_files = self.renderer == "egl"
        self._proj = p.computeProjectionMatrixFOV(
            camera.fov_deg, camera.width / camera.height, camera.near, camera.far, physicsClientId=self.client
        )
        self._frame_proj = self._aligned(self._proj, camera.width, camera.height)  # every frame's, made once
        self._textures: dict[str, int] = {}
        self.layout: RoomLayout | None = None
        self.bodies: dict[int, int] = {}  # instance id → body uid
        self.structure: dict[str, int] = {}  # floor / walls / ceiling → body uid
        self._lut = np.full(1, -1, dtype=np.int32)
        self._keys: tuple[np.ndarray, np.ndarray] = (np.zeros(0, np.intp), np.zeros(0, np.intp))
        self.light_direction = (0.4, 0.3, 1.0)
        h, w = camera.height, camera.width
        self._rows = np.broadcast_to(np.arange(h, dtype=np.intp)[:, None], (h, w))
        self._cols = np.broadcast_to(np.arange(w, dtype=np.intp)[None, :], (h, w))
        #: render the segmentation channel (and so ``Frame.seg`` / ``Frame.objects``); when off,
        #: every frame has an all-background seg (one shared read-only array) and no objects
        self.segmentation = True
        self._no_seg = np.full((h, w), -1, dtype=np.int32)
        self._no_seg.flags.writeable = False
        problem = self.self_check()
        if problem is not None:
            if renderer != "auto" or self.renderer == "tiny":
                self.close()
                raise SemxError(f"renderer {self.renderer!r} draws blank frames: {problem}")
            self._fall_back(problem)

    # the renderer's self-check ----------------------------------------------------------------

    def self_check(self) -> str | None:
        """Render a probe room (a textured floor and wall from OBJ-or-vertex meshes, as the shell
        is built, and a box of furniture) and say what is wrong with the frame, or None.

        A frame that is all far plane, or all one colour, or that lacks the furniture's segment
        is wrong: a renderer that draws it would train an agent on blank frames."""
        from semx.scenes.layout import RoomLayout

        layout = RoomLayout.probe()
        self.build(layout)
        cam = self.camera
        pose = Pose(0.6, 1.0, 0.0)
        rgba, zbuf, seg = self.render_raw(self.view_matrix(pose))
        h, w = cam.height, cam.width
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[..., :3]
        zbuf = np.asarray(zbuf, dtype=np.float32).reshape(h, w)
        seg_ids = set(np.unique(np.asarray(seg, dtype=np.int64)).tolist())
        self.p.resetSimulation(physicsClientId=self.client)
        self._textures.clear()
        self.layout = None
        if float((zbuf < 0.99999).mean()) < 0.5:
            return f"{100 * float((zbuf >= 0.99999).mean()):.0f} % of a probe room's pixels are at the far plane"
        if int(rgb.reshape(-1, 3).std(axis=0).max()) == 0:
            return "a probe room's frame is all one colour"
        if not set(self.bodies.values()) <= seg_ids:
            return "a probe room's furniture is missing from the segmentation"
        return None

    def _fall_back(self, problem: str) -> None:
        """``auto`` chose EGL and EGL failed its self-check: TinyRenderer instead, with one line."""
        p = self.p
        rendering.disconnect(self.client)  # a client that had the plugin cannot use TinyRenderer
        self.client, self._plugin = p.connect(p.DIRECT), -1
        self.fallback = f"renderer: EGL ({self.choice.device or 'unnamed device'}) failed its self-check " \
                        f"({problem}); using TinyRenderer"
        self.choice = rendering.Choice("tiny", f"auto: TinyRenderer, as EGL failed its self-check ({problem})")
        self.renderer = "tiny"
        self._renderer_flag = p.ER_TINY_RENDERER
        self._frame_proj = self._proj
        self.mesh_files = False
        problem_again = self.self_check()
        if problem_again is not None:
            self.close()
            raise SemxError(f"renderer 'tiny' draws blank frames: {problem_again}")

    # building --------------------------------------------------------------------------------

    def texture(self, path_or_name: str) -> int:
        path = _path(path_or_name)
        tex = self._textures.get(path)
        if tex is None:
            tex = self.p.loadTexture(path, physicsClientId=self.client)
            self._textures[path] = tex
        return tex

    def build(self, layout: RoomLayout, paintings: list[str] | None = None) -> None:
        """Clear the client and build ``layout`` (the one expensive call of a scene switch)."""
        if self.renderer == "egl":
            self._builds += 1
            if self._builds > EGL_BUILDS_PER_CLIENT:
                self._fresh_client()
        p, c = self.p, self.client
        p.resetSimulation(physicsClientId=c)
        self._textures.clear()
        if self._plugin >= 0:  # resetSimulation keeps plugins; nothing to reload
            pass
        self.layout = layout
        self.light_direction = layout.light_direction
        # Furniture first: TinyRenderer draws bodies in the order they were made and tests depth
        # before it shades a pixel, and furniture always stands in front of the room's shell, so
        # the shell's pixels behind it are never shaded (benchmarks.md, "Rendering").
        if self.furniture_first:
            self.bodies = self._furniture(layout, paintings)
        self.structure = {
            "floor": self._surface(layout.floor_texture, 0.0, up=True, tile=FLOOR_TILE_M),
            "ceiling": self._surface(layout.ceiling_texture, layout.wall_height, up=False, tile=CEILING_TILE_M),
            "walls": self._walls(layout.wall_texture),
        }
        if not self.furniture_first:
            self.bodies = self._furniture(layout, paintings)
        self._index()

    def _fresh_client(self) -> None:
        """Swap the EGL client for a new one, which frees what the plugin held (see
        :data:`EGL_BUILDS_PER_CLIENT`); the renderer and its device stay what they were."""
        rendering.disconnect(self.client)
        client, _, plugin = rendering.open_client("egl", self.camera.width, self.camera.height)
        self.client, self._plugin, self._builds = client, plugin, 1

    def _index(self) -> None:
        """The body uid → instance id table that turns segmentation into instance ids."""
        top = max([*self.bodies.values(), *self.structure.values()]) + 2
        self._lut = np.full(top + 1, -1, dtype=np.int32)
        for iid, uid in self.bodies.items():
            self._lut[uid + 1] = iid
        stride = len(self._lut) + 1
        self._keys = (self._rows.ravel() * stride, self._cols.ravel() * stride)

    def _furniture(self, layout: RoomLayout, paintings: list[str] | None) -> dict[int, int]:
        bodies = {}
        for o in layout.objects:
            painting = None
            if o.label == "painting" and paintings:
                painting = paintings[o.variant % len(paintings)]
            bodies[o.instance_id] = self._object(o, painting)
        return bodies

    def _mesh_body(self, mesh: Mesh | str, texture: str) -> int:
        """A static body showing ``mesh``: vertex lists (TinyRenderer) or an OBJ file (EGL)."""
        p, c = self.p, self.client
        if isinstance(mesh, str):
            vis = p.createVisualShape(p.GEOM_MESH, fileName=mesh, rgbaColor=[1, 1, 1, 1], physicsClientId=c)
            uid: int = p.createMultiBody(0, -1, vis, [0, 0, 0], physicsClientId=c)
            return uid
        verts, idx, uvs, normals = mesh
        vis = p.createVisualShape(p.GEOM_MESH, vertices=verts, indices=idx, uvs=uvs, normals=normals,
                                  rgbaColor=[1, 1, 1, 1], physicsClientId=c)
        uid = p.createMultiBody(0, -1, vis, [0, 0, 0], physicsClientId=c)
        p.changeVisualShape(uid, -1, textureUniqueId=self.texture(texture), physicsClientId=c)
        return uid

    def _surface(self, texture: str, z: float, up: bool, tile: float) -> int:
        assert self.layout is not None, "build() sets the layout first"
        rects = tuple((float(r[0]), float(r[1]), float(r[2]), float(r[3])) for r in self.layout.rects)
        if self.mesh_files:
            return self._mesh_body(surface_obj(rects, z, up, tile, self.shell_quad_m, _path(texture)), texture)
        return self._mesh_body(surface_mesh(rects, z, up, tile, self.shell_quad_m), texture)

    def _walls(self, texture: str) -> int:
        layout = self.layout
        assert layout is not None, "build() sets the layout first"
        walls = tuple(((a[0], a[1]), (b[0], b[1]), (n[0], n[1])) for a, b, n in layout.walls())
        if self.mesh_files:
            return self._mesh_body(walls_obj(walls, layout.wall_height, self.shell_quad_m, _path(texture)), texture)
        return self._mesh_body(walls_mesh(walls, layout.wall_height, self.shell_quad_m), texture)

    def _visual(self, part: Part) -> int:
        p, c = self.p, self.client
        rgba = [*part.color, 1.0]
        shape: int
        if self.mesh_files and part.texture and part.shape in ("box", "mesh"):
            # under EGL the texture travels in the mesh file's material (see meshfiles)
            path = (meshfiles.box_obj(part.dims, _path(part.texture)) if part.shape == "box"
                    else meshfiles.retextured_obj(str(part.mesh), _path(part.texture)))
            orn = [0, 0, 0, 1] if part.shape == "box" else list(part.mesh_orn)
            scale = [1, 1, 1] if part.shape == "box" else list(part.mesh_scale)
            shape = p.createVisualShape(p.GEOM_MESH, fileName=path, meshScale=scale, visualFrameOrientation=orn,
                                        rgbaColor=rgba, physicsClientId=c)
        elif part.shape == "box":
            shape = p.createVisualShape(p.GEOM_BOX, halfExtents=[d / 2 for d in part.dims], rgbaColor=rgba,
                                        physicsClientId=c)
        elif part.shape == "cyl":
            shape = p.createVisualShape(p.GEOM_CYLINDER, radius=part.dims[0], length=part.dims[2], rgbaColor=rgba,
                                        physicsClientId=c)
        elif part.shape == "sphere":
            shape = p.createVisualShape(p.GEOM_SPHERE, radius=part.dims[0], rgbaColor=rgba, physicsClientId=c)
        else:
            shape = p.createVisualShape(p.GEOM_MESH, fileName=part.mesh, meshScale=list(part.mesh_scale),
                                        visualFrameOrientation=list(part.mesh_orn), rgbaColor=rgba, physicsClientId=c)
        return shape

    def _object(self, o: Placed, painting: str | None) -> int:
        p, c = self.p, self.client
        plist = parts(o, painting)
        vis = [self._visual(part) for part in plist]
        n = len(plist)
        orn = p.getQuaternionFromEuler([0, 0, o.yaw])
        uid: int = p.createMultiBody(
            baseMass=0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=-1,
            basePosition=[o.x, o.y, o.z], baseOrientation=orn,
            linkMasses=[0] * n, linkCollisionShapeIndices=[-1] * n, linkVisualShapeIndices=vis,
            linkPositions=[list(part.pos) for part in plist], linkOrientations=[[0, 0, 0, 1]] * n,
            linkInertialFramePositions=[[0, 0, 0]] * n, linkInertialFrameOrientations=[[0, 0, 0, 1]] * n,
            linkParentIndices=[0] * n, linkJointTypes=[p.JOINT_FIXED] * n, linkJointAxis=[[0, 0, 1]] * n,
            physicsClientId=c,
        )
        for i, part in enumerate(plist):
            if part.texture and not (self.mesh_files and part.shape in ("box", "mesh")):
                p.changeVisualShape(uid, i, textureUniqueId=self.texture(part.texture), physicsClientId=c)
        return uid

    # changing what is built ----------------------------------------------------------------

    def move_object(self, o: Placed) -> None:
        uid = self.bodies[o.instance_id]
        orn = self.p.getQuaternionFromEuler([0, 0, o.yaw])
        self.p.resetBasePositionAndOrientation(uid, [o.x, o.y, o.z], orn, physicsClientId=self.client)

    def set_texture(self, which: str, texture: str) -> None:
        """Show ``texture`` on the ``floor``, ``ceiling`` or ``walls``."""
        if not self.mesh_files:
            self.p.changeVisualShape(self.structure[which], -1, textureUniqueId=self.texture(texture),
                                     physicsClientId=self.client)
            return
        # the texture is part of the OBJ file: the surface is rebuilt from the file with it
        layout = self.layout
        assert layout is not None, "build() comes before set_texture()"
        self.p.removeBody(self.structure[which], physicsClientId=self.client)
        if which == "walls":
            self.structure[which] = self._walls(texture)
        else:
            up = which == "floor"
            self.structure[which] = self._surface(texture, 0.0 if up else layout.wall_height, up=up,
                                                  tile=FLOOR_TILE_M if up else CEILING_TILE_M)
        self._index()

    def set_color(self, o: Placed, scale: tuple[float, float, float]) -> None:
        """Tint every untextured part of ``o`` by ``scale`` (per channel) relative to its colour."""
        uid = self.bodies[o.instance_id]
        for i, part in enumerate(parts(o)):
            if part.texture is None:
                col = [min(1.0, v * s) for v, s in zip(part.color, scale)]
                self.p.changeVisualShape(uid, i, rgbaColor=[*col, 1.0], physicsClientId=self.client)

    # rendering -------------------------------------------------------------------------------

    def view_matrix(self, pose: Pose, height: float | None = None) -> tuple[float, ...]:
        h = self.camera.height_m if height is None else height
        fx, fy = math.cos(pose.yaw), math.sin(pose.yaw)
        matrix: tuple[float, ...] = self.p.computeViewMatrix(
            [pose.x, pose.y, h], [pose.x + fx, pose.y + fy, h], [0, 0, 1], physicsClientId=self.client)
        return matrix

    def render_raw(self, view: Sequence[float], proj: Sequence[float] | None = None, width: int | None = None,
                   height: int | None = None, segmentation: bool = True) -> tuple[Any, Any, Any]:
        """One ``getCameraImage`` call: ``(rgba, depth buffer, seg)``; without ``segmentation``
        the renderer skips that channel (``ER_NO_SEGMENTATION_MASK``) and ``seg`` is meaningless."""
        w = width or self.camera.width
        h = height or self.camera.height
        out = self.p.getCameraImage(
            w, h, view, self._frame_proj if proj is None and (w, h) == (self.camera.width, self.camera.height)
            else self._aligned(proj or self._proj, w, h), renderer=self._renderer_flag, shadow=0,
            lightDirection=list(self.light_direction), lightAmbientCoeff=TINY_AMBIENT, lightDiffuseCoeff=TINY_DIFFUSE,
            lightSpecularCoeff=0.0, flags=0 if segmentation else self.p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self.client,
        )
        return out[2], out[3], out[4]

    def _aligned(self, proj: Sequence[float], width: int, height: int) -> Sequence[float]:
        """``proj`` as the renderer in use needs it to put a pixel where TinyRenderer puts it.

        TinyRenderer and OpenGL sample a pixel half a pixel apart, so the same projection gives
        EGL images shifted by half a pixel (a depth difference of 5 mm at the median, and
        silhouettes one pixel off on one side). Shifting EGL's projection by half a pixel in
        each axis aligns the two: the median depth difference falls to 0.1 mm and the
        segmentations agree on 99.9+ % of pixels (``tests/test_render_parity.py``)."""
        if self.renderer != "egl":
            return proj
        shifted = list(proj)
        shifted[8] -= 1.0 / width  # x_ndc and y_ndc move by -1/size: half a pixel left and down
        shifted[9] -= 1.0 / height
        return shifted

    def frame(self, pose: Pose, collided: bool, scene_id: str) -> Frame:
        rgba, zbuf, seg = self.render_raw(self.view_matrix(pose), segmentation=self.segmentation)
        cam = self.camera
        h, w = cam.height, cam.width
        rgb = cv2.cvtColor(np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4), cv2.COLOR_RGBA2RGB)  # a new array
        zbuf = np.asarray(zbuf, dtype=np.float32).reshape(h, w)
        near, far = np.float32(cam.near), np.float32(cam.far)
        depth = (far * near) / (far - (far - near) * zbuf)  # GL depth buffer → metres along the axis
        if not self.segmentation:
            return Frame(rgb=rgb, depth=depth, seg=self._no_seg, pose=pose, collided=collided, objects=[],
                         scene_id=scene_id, camera=cam)
        seg_arr = np.asarray(seg, dtype=np.int32).reshape(h, w)
        inst = np.take(self._lut, seg_arr + 1)  # seg holds body uids (< len(lut) - 1) or -1
        return Frame(rgb=rgb, depth=depth, seg=inst, pose=pose, collided=collided,
                     objects=self.visible_objects(inst, depth), scene_id=scene_id, camera=cam)

    def visible_objects(self, inst: np.ndarray, depth: np.ndarray) -> list[VisibleObject]:
        """Ground truth of the instances in ``inst``, vectorised over the whole frame."""
        layout = self.layout
        if layout is None or not layout.objects:
            return []
        n = len(self._lut)  # instance ids < number of objects < len(lut)
        flat = inst.ravel() + 1
        h, w = inst.shape
        # pixels per instance and row, and per instance and column, via one bincount each (no
        # per-id scans); the pixel counts are the row counts summed
        row_keys, col_keys = self._keys
        per_row = np.bincount(row_keys + flat, minlength=h * (n + 1)).reshape(h, n + 1)
        counts = per_row.sum(axis=0)
        ids = np.nonzero(counts[1:])[0]
        if ids.size == 0:
            return []
        rows = per_row.T > 0
        cols = np.bincount(col_keys + flat, minlength=w * (n + 1)).reshape(w, n + 1).T > 0
        # median depth on a stride-2 subsample (a quarter of the work); exact for small objects
        sub_i = inst[::2, ::2]
        sub_d = depth[::2, ::2]
        labels = {o.instance_id: o.label for o in layout.objects}
        out = []
        for iid in ids.tolist():
            r = np.flatnonzero(rows[iid + 1])
            cidx = np.flatnonzero(cols[iid + 1])
            y0, y1, x0, x1 = int(r[0]), int(r[-1]) + 1, int(cidx[0]), int(cidx[-1]) + 1
            d = sub_d[sub_i == iid]
            if d.size < 8:
                d = depth[inst == iid]
            dist = float(np.median(d))
            pixels = int(counts[iid + 1])
            out.append(VisibleObject(
                instance_id=iid, label=labels.get(iid, "unknown"), pixels=pixels, distance=dist,
                bbox=(x0, y0, x1, y1), total_pixels=pixels,
                truncated=x0 == 0 or y0 == 0 or x1 == w or y1 == h,
            ))
        return out

    def close(self) -> None:
        if self.client is not None and self.client >= 0:
            try:
                rendering.disconnect(self.client)
            except Exception:  # noqa: BLE001 - already disconnected
                pass
            self.client = -1
