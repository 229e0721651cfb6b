"""A tiny real pybullet world rendered with getCameraImage into semx Frames (tests only)."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pybullet_data

from semx.protocols import CameraIntrinsics, Frame, Pose, VisibleObject


class PbScene:
    def __init__(self, floor: bool = True):
        self.cid = p.connect(p.DIRECT)
        self.labels: dict[int, str] = {}
        self.floor = -1
        if floor:
            p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self.cid)
            self.floor = p.loadURDF("plane.urdf", physicsClientId=self.cid)  # checkered: plenty of corners

    def add_box(self, label, pos, half, rgba=(0.8, 0.2, 0.2, 1.0)):
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=self.cid)
        body = p.createMultiBody(0, -1, vis, basePosition=pos, physicsClientId=self.cid)
        if label:
            self.labels[body] = label
        return body

    def move(self, body, pos):
        p.resetBasePositionAndOrientation(body, pos, (0, 0, 0, 1), physicsClientId=self.cid)

    def _raw(self, pose: Pose, cam: CameraIntrinsics):
        eye = (pose.x, pose.y, cam.height_m)
        fwd = (math.cos(pose.yaw), math.sin(pose.yaw))
        view = p.computeViewMatrix(eye, (eye[0] + fwd[0], eye[1] + fwd[1], eye[2]), (0, 0, 1))
        proj = p.computeProjectionMatrixFOV(cam.fov_deg, cam.width / cam.height, cam.near, cam.far)
        _, _, rgb, depth, seg = p.getCameraImage(
            cam.width, cam.height, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=self.cid
        )
        rgb = np.reshape(np.asarray(rgb, dtype=np.uint8), (cam.height, cam.width, 4))[..., :3].copy()
        d = np.reshape(np.asarray(depth, dtype=np.float32), (cam.height, cam.width))
        z = cam.far * cam.near / (cam.far - (cam.far - cam.near) * d)
        seg = np.reshape(np.asarray(seg, dtype=np.int32), (cam.height, cam.width))
        return rgb, z.astype(np.float32), seg

    def render(self, pose: Pose, cam: CameraIntrinsics, occlusion: bool = False) -> Frame:
        rgb, z, seg = self._raw(pose, cam)
        seg = np.where(np.isin(seg, list(self.labels)), seg, -1).astype(np.int32)
        objects = []
        for body, label in self.labels.items():
            mask = seg == body
            n = int(mask.sum())
            if n == 0:
                continue
            ys, xs = np.nonzero(mask)
            bbox = (int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1)
            total = self._alone_pixels(body, pose, cam) if occlusion else n
            truncated = bbox[0] == 0 or bbox[1] == 0 or bbox[2] == cam.width or bbox[3] == cam.height
            objects.append(VisibleObject(body, label, n, float(np.median(z[mask])), bbox, total, truncated))
        return Frame(rgb=rgb, depth=z, seg=seg, pose=pose, objects=objects, camera=cam)

    def _alone_pixels(self, body, pose, cam) -> int:
        n_bodies = p.getNumBodies(physicsClientId=self.cid)
        others = [p.getBodyUniqueId(i, physicsClientId=self.cid) for i in range(n_bodies)]
        others = [b for b in others if b not in (body, self.floor)]
        saved = {b: p.getBasePositionAndOrientation(b, physicsClientId=self.cid) for b in others}
        for i, b in enumerate(others):
            p.resetBasePositionAndOrientation(b, (1000.0 + 10 * i, 1000.0, 0), (0, 0, 0, 1), physicsClientId=self.cid)
        try:
            _, _, seg = self._raw(pose, cam)
        finally:
            for b, (pos, orn) in saved.items():
                p.resetBasePositionAndOrientation(b, pos, orn, physicsClientId=self.cid)
        return int((seg == body).sum())

    def close(self):
        p.disconnect(self.cid)
