"""Building the bodies of a room in a pybullet client: textures cached per client, static mesh
bodies, and the furniture, one multi-body per object with a link per part; and changing them
after the build (a moved object, a tinted one). A base of :class:`~semx.scenes.world.BulletWorld`."""

from __future__ import annotations

import math
from typing import Any

from semx.scenes import assets, meshfiles
from semx.scenes.layout import Placed, RoomLayout
from semx.scenes.models import Part, parts
from semx.scenes.shell import Mesh


def _path(texture: str) -> str:
    """A texture name (:func:`semx.scenes.assets.texture_path`) or file path, as a file path."""
    return texture if "/" in texture else assets.texture_path(texture)


class BodyBuilder:
    """Textures and bodies in :attr:`client` (see the module doc)."""

    p: Any
    client: int
    mesh_files: bool
    light_direction: tuple[float, float, float]
    _textures: dict[str, int]
    bodies: dict[int, int]
    #: per instance: what it was built as (its placement and painting), and its tint
    _built: dict[int, tuple[Placed, str | None]]
    _tints: dict[int, tuple[float, float, float]]

    def texture(self, path_or_name: str) -> int:
        path = _path(path_or_name)
        tex = self._textures.get(path)
        if tex is None:
            tex = self.p.loadTexture(path, physicsClientId=self.client)
            self._textures[path] = tex
        return tex

    def _furniture(self, layout: RoomLayout, paintings: list[str] | None) -> dict[int, int]:
        bodies = {}
        self._built, self._tints = {}, {}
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
        return int(uid)

    def _visual(self, part: Part, light: tuple[float, float, float]) -> int:
        """The visual shape of ``part``; ``light`` is the light's direction in the part's frame."""
        p, c = self.p, self.client
        rgba = [*part.color, 1.0]
        shape: int
        if self.mesh_files and part.shape == "box":
            # under EGL every box is an OBJ file: flat faces as TinyRenderer's GEOM_BOX has (the GL
            # renderer shades its own boxes smoothly, with corner normals), each face's normal the
            # one that makes EGL shade it as TinyRenderer does, its texture, if any, in the file's
            # material (see meshfiles and shading)
            path = meshfiles.box_obj(part.dims, _path(part.texture) if part.texture else None, light)
            shape = p.createVisualShape(p.GEOM_MESH, fileName=path, rgbaColor=rgba, physicsClientId=c)
        elif self.mesh_files and part.texture and part.shape == "mesh":
            # under EGL the texture travels in the mesh file's material (see meshfiles)
            shape = p.createVisualShape(p.GEOM_MESH, fileName=meshfiles.retextured_obj(str(part.mesh), _path(part.texture)),
                                        meshScale=list(part.mesh_scale), visualFrameOrientation=list(part.mesh_orn),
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
        return int(shape)

    def _object(self, o: Placed, painting: str | None) -> int:
        p, c = self.p, self.client
        plist = parts(o, painting)
        cy, sy = math.cos(o.yaw), math.sin(o.yaw)
        lx, ly, lz = self.light_direction
        local = (cy * lx + sy * ly, -sy * lx + cy * ly, lz)  # the light in the object's frame
        vis = [self._visual(part, local) for part in plist]
        self._built[o.instance_id] = (o, painting)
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

    def move_object(self, o: Placed) -> None:
        """Move ``o``'s body to its new placement; under EGL one that turned is rebuilt, as its
        boxes' shading depends on their direction to the light."""
        built, painting = self._built[o.instance_id]
        if self.mesh_files and o.yaw != built.yaw:
            self._rebuild_object(o, painting)
            return
        uid = self.bodies[o.instance_id]
        orn = self.p.getQuaternionFromEuler([0, 0, o.yaw])
        self.p.resetBasePositionAndOrientation(uid, [o.x, o.y, o.z], orn, physicsClientId=self.client)
        self._built[o.instance_id] = (o, painting)

    def _rebuild_object(self, o: Placed, painting: str | None) -> None:
        """Build ``o`` anew (a new body uid: the caller re-indexes), keeping its tint."""
        self.p.removeBody(self.bodies[o.instance_id], physicsClientId=self.client)
        self.bodies[o.instance_id] = self._object(o, painting)
        if o.instance_id in self._tints:
            self.set_color(o, self._tints[o.instance_id])

    def _rebuild_furniture(self) -> None:
        for o, painting in list(self._built.values()):
            self._rebuild_object(o, painting)

    def set_color(self, o: Placed, scale: tuple[float, float, float]) -> None:
        """Tint every untextured part of ``o`` by ``scale`` (per channel) relative to its colour."""
        self._tints[o.instance_id] = scale
        uid = self.bodies[o.instance_id]
        for i, part in enumerate(parts(o)):
            if part.texture is None:
                col = [min(1.0, v * s) for v, s in zip(part.color, scale)]
                self.p.changeVisualShape(uid, i, rgbaColor=[*col, 1.0], physicsClientId=self.client)
