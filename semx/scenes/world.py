"""A :class:`~semx.scenes.layout.RoomLayout` built in one pybullet client, and its camera.

One :class:`BulletWorld` owns one ``DIRECT`` client for its whole life. Switching rooms calls
``resetSimulation`` on that client and rebuilds; textures are cached by path per client and
reloaded only after a reset, so thousands of episodes in one process neither add clients nor
grow memory (see ``benchmarks/env_step.py``).

Rendering is one ``getCameraImage`` call per frame; everything else is vectorised NumPy on the
buffers it returns (no per-pixel Python).

:class:`BulletWorld` holds the client and the build of a room; the room's shell meshes are
:mod:`semx.scenes.shell`'s, the bodies and their textures :mod:`semx.scenes.bodies`' and the
camera and frames :mod:`semx.scenes.camera`'s.
"""

from __future__ import annotations

import numpy as np

from semx.errors import SemxError
from semx.protocols import CameraIntrinsics, Pose
from semx.scenes import rendering
from semx.scenes.bodies import BodyBuilder, _path
from semx.scenes.camera import CameraView
from semx.scenes.shading import TINY_AMBIENT, TINY_DIFFUSE
from semx.scenes.layout import Placed, RoomLayout
from semx.scenes.shell import (
    CEILING_TILE_M,
    FLOOR_TILE_M,
    SHELL_QUAD_M,
    WALL_TILE_M,
    Mesh,
    MeshKey,
    shell_obj,
    surface_mesh,
    walls_mesh,
)

__all__ = [
    "CEILING_TILE_M", "EGL_BUILDS_PER_CLIENT", "FLOOR_TILE_M", "SHELL_QUAD_M", "TINY_AMBIENT", "TINY_DIFFUSE",
    "WALL_TILE_M", "BulletWorld", "Mesh", "shell_obj", "surface_mesh", "walls_mesh",
]

#: under EGL, a client is replaced by a fresh one after this many room builds: the plugin keeps
#: every texture it was given until its client disconnects (about 12 MiB per room), so a long
#: run that switches rooms would otherwise grow without end (benchmarks/env_step.py's soak)
EGL_BUILDS_PER_CLIENT = 8


class BulletWorld(BodyBuilder, CameraView):
    """The pybullet side of a scene plugin: build a layout, render a pose."""

    #: the room's shell is built of quads at most this long on a side (see :func:`semx.scenes.shell._cuts`)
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
        self._built: dict[int, tuple[Placed, str | None]] = {}
        self._tints: dict[int, tuple[float, float, float]] = {}
        self.structure: dict[str, int] = {}  # floor / walls / ceiling → body uid
        self._shell_textures: dict[str, str] = {}  # floor / walls / ceiling → its texture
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
        self.structure, self._shell_textures = {}, {}
        self._shell("floor", layout.floor_texture)
        self._shell("ceiling", layout.ceiling_texture)
        self._shell("walls", layout.wall_texture)
        if not self.furniture_first:
            self.bodies = self._furniture(layout, paintings)
        self._index()

    def _fresh_client(self) -> None:
        """Swap the EGL client for a new one, which frees what the plugin held (see
        :data:`EGL_BUILDS_PER_CLIENT`); the renderer and its device stay what they were."""
        rendering.disconnect(self.client)
        client, _, plugin = rendering.open_client("egl", self.camera.width, self.camera.height)
        self.client, self._plugin, self._builds = client, plugin, 1

    def _shell_mesh(self, which: str) -> MeshKey:
        """The key :func:`semx.scenes.shell.shell_objs` takes for the ``floor``, ``ceiling`` or
        ``walls`` of the room (the arguments of :func:`surface_mesh` or :func:`walls_mesh`)."""
        layout = self.layout
        assert layout is not None, "build() sets the layout first"
        if which == "walls":
            walls = tuple(((a[0], a[1]), (b[0], b[1]), (n[0], n[1])) for a, b, n in layout.walls())
            return "walls", (walls, layout.wall_height, self.shell_quad_m)
        rects = tuple((float(r[0]), float(r[1]), float(r[2]), float(r[3])) for r in layout.rects)
        up = which == "floor"
        return "surface", (rects, 0.0 if up else layout.wall_height, up, FLOOR_TILE_M if up else CEILING_TILE_M,
                           self.shell_quad_m)

    def _shell(self, which: str, texture: str) -> None:
        """Build the ``floor``, ``ceiling`` or ``walls`` with ``texture`` into :attr:`structure`:
        a body of vertex lists under TinyRenderer, of an OBJ file under EGL whose normals make
        EGL shade it as TinyRenderer does (:mod:`semx.scenes.shading`)."""
        kind, args = self._shell_mesh(which)
        self._shell_textures[which] = texture
        if not self.mesh_files:
            mesh = surface_mesh(*args) if kind == "surface" else walls_mesh(*args)
            self.structure[which] = self._mesh_body(mesh, texture)
            return
        self.structure[which] = self._mesh_body(shell_obj((kind, args), _path(texture), self.light_direction), texture)

    def set_texture(self, which: str, texture: str) -> None:
        """Show ``texture`` on the ``floor``, ``ceiling`` or ``walls``."""
        if not self.mesh_files:
            self.p.changeVisualShape(self.structure[which], -1, textureUniqueId=self.texture(texture),
                                     physicsClientId=self.client)
            return
        # the texture is part of the OBJ files: the surface is rebuilt from them with it
        assert self.layout is not None, "build() comes before set_texture()"
        self._rebuild_shell(which, texture)
        self._index()

    def set_light(self, direction: tuple[float, float, float]) -> None:
        """Light the built room from ``direction``; under EGL the shell and the furniture are
        rebuilt with the shading that matches TinyRenderer's under the new light
        (:mod:`semx.scenes.shading`)."""
        self.light_direction = direction
        if self.mesh_files and self.layout is not None:
            for which, texture in list(self._shell_textures.items()):
                self._rebuild_shell(which, texture)
            self._rebuild_furniture()
            self._index()

    def move_object(self, o: Placed) -> None:
        super().move_object(o)
        self._index()  # a body rebuilt under EGL has a new uid

    def _rebuild_shell(self, which: str, texture: str) -> None:
        self.p.removeBody(self.structure.pop(which), physicsClientId=self.client)
        self._shell(which, texture)

    def close(self) -> None:
        if self.client is not None and self.client >= 0:
            try:
                rendering.disconnect(self.client)
            except Exception:  # noqa: BLE001 - already disconnected
                pass
            self.client = -1
