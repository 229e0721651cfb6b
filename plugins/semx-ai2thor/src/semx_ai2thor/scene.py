"""``ai2thor``: AI2-THOR's iTHOR FloorPlans through ``ai2thor.controller.Controller``.

Mapping to the semx contract:

* ids ``FloorPlan1``–``30`` (kitchens), ``201``–``230`` (living rooms), ``301``–``330``
  (bedrooms), ``401``–``430`` (bathrooms); sets like the built-in rooms: the first 20 of each
  type train, 21–22 validate, 23–30 test;
* actions: MoveForward → ``MoveAhead(moveMagnitude)``, RotateLeft/Right → ``RotateLeft/Right
  (degrees)``; ``lastActionSuccess == False`` on a move is the collision flag;
* frames: ``event.frame`` (RGB), ``event.depth_frame`` (metres), ``event.instance_masks``
  (objectId → mask) become ``seg`` with one integer per objectId (sorted per scene);
* ground truth: ``event.metadata["objects"]`` (objectType as the class label, position);
* poses: Unity is y-up and left-handed; semx ``(x, y, yaw)`` is ``(position.x, position.z,
  radians(90 − rotation.y))``;
* the start pose is a reachable position (``GetReachablePositions``) drawn from the seed,
  with a heading drawn from the seed, reached by ``Teleport``;
* the top-down map: reachable cells from the same positions on the controller's grid.

The controller is created lazily, from ``ctx.extras["ai2thor_controller_factory"]`` when given
(a callable taking the Controller's keyword arguments; tests inject a stand-in there), else
from ``Params.controller_factory`` (``"module:callable"``), else ``ai2thor.controller.Controller``.
"""

from __future__ import annotations

import importlib
import math
from typing import Any, Mapping, Sequence

import numpy as np
from pydantic import Field

from semx.errors import PluginError, SemxError
from semx.protocols import Action, CameraIntrinsics, Frame, PluginContext, PluginParams, Pose, TopDownMap, VisibleObject
from semx.scenes.base import resolve_selector

TYPES = {"kitchen": 0, "living_room": 200, "bedroom": 300, "bathroom": 400}


def floorplans(numbers) -> list[str]:
    return [f"FloorPlan{base + i}" for base in TYPES.values() for i in numbers]


SCENE_SETS: dict[str, list[str]] = {
    "train": floorplans(range(1, 21)),
    "val": floorplans(range(21, 23)),
    "test": floorplans(range(23, 31)),
    "all": floorplans(range(1, 31)),
    **{kind: [f"FloorPlan{base + i}" for i in range(1, 31)] for kind, base in TYPES.items()},
}

#: AI2-THOR object types that appear in iTHOR rooms (the detector vocabulary)
OBJECT_TYPES = sorted("""
AlarmClock Apple ArmChair BaseballBat BasketBall Bathtub Bed Blinds Book Boots Bottle Bowl Box Bread
ButterKnife Cabinet Candle CD CellPhone Chair Cloth CoffeeMachine CoffeeTable CounterTop CreditCard Cup
Curtains Desk DeskLamp DiningTable DishSponge Drawer Dresser Egg Faucet FloorLamp Fork Fridge GarbageCan
HandTowel HousePlant Kettle KeyChain Knife Ladle Laptop LaundryHamper Lettuce LightSwitch Microwave Mirror
Mug Newspaper Ottoman Painting Pan PaperTowelRoll Pen Pencil PepperShaker Pillow Plate Plunger Poster Pot
Potato RemoteControl Safe SaltShaker ScrubBrush Shelf ShelvingUnit ShowerCurtain ShowerDoor ShowerGlass
ShowerHead SideTable Sink SinkBasin SoapBar SoapBottle Sofa Spatula Spoon SprayBottle Statue Stool
StoveBurner StoveKnob TVStand TeddyBear Television TennisRacket TissueBox Toaster Toilet ToiletPaper
ToiletPaperHanger Towel TowelHolder Vase Watch WateringCan Window WineBottle
""".split())


class Ai2ThorParams(PluginParams):
    controller_factory: str | None = Field(
        None, description="`module:callable` building the controller; null uses ai2thor.controller.Controller."
    )
    grid_size: float = Field(0.25, gt=0.0, le=1.0, description="Controller gridSize and top-down cell, metres.")
    visibility_distance: float = Field(1.5, gt=0.0, le=20.0, description="visibilityDistance for object visibility, metres.")
    snap_to_grid: bool = Field(False, description="Controller snapToGrid (False allows any step size).")
    controller_kwargs: dict[str, Any] = Field(
        default_factory=dict, description="Extra keyword arguments for the Controller (e.g. platform)."
    )


class Ai2ThorScene:
    """The iTHOR FloorPlans behind the semx Scene protocol (see the module docstring)."""

    Params = Ai2ThorParams
    renderer = "unity"

    def __init__(self, params: Ai2ThorParams, ctx: PluginContext):
        self.params = params
        self.ctx = ctx
        extras = dict(ctx.extras or {})
        self.camera = ctx.camera or CameraIntrinsics(640, 480, 90.0)
        self.step_size = float(extras.get("step_size_m", 0.25))
        self.rotation_deg = float(extras.get("rotation_deg", 30.0))
        self._factory = extras.get("ai2thor_controller_factory")
        self.controller: Any = None
        self.scene_id: str | None = None
        self.pose = Pose(0.0, 0.0, 0.0)
        self._event: Any = None
        self._ids: dict[str, int] = {}
        self._reachable: list[tuple[float, float]] = []

    # catalogue ---------------------------------------------------------------------------

    def scene_sets(self) -> Mapping[str, Sequence[str]]:
        return SCENE_SETS

    def object_classes(self) -> list[str]:
        return list(OBJECT_TYPES)

    def resolve(self, selector: str | Sequence[str]) -> list[str]:
        return resolve_selector(selector, SCENE_SETS, id_hint="ids look like 'FloorPlan1', 'FloorPlan201'")

    # the controller ----------------------------------------------------------------------

    def _controller_kwargs(self, scene_id: str) -> dict[str, Any]:
        cam = self.camera
        return {
            "scene": scene_id, "width": cam.width, "height": cam.height, "fieldOfView": cam.fov_deg,
            "gridSize": self.params.grid_size, "rotateStepDegrees": self.rotation_deg,
            "visibilityDistance": self.params.visibility_distance, "snapToGrid": self.params.snap_to_grid,
            "renderDepthImage": True, "renderInstanceSegmentation": True, **self.params.controller_kwargs,
        }

    def _make_controller(self, scene_id: str) -> Any:
        factory = self._factory
        if factory is None and self.params.controller_factory:
            mod, _, attr = self.params.controller_factory.partition(":")
            try:
                factory = getattr(importlib.import_module(mod), attr)
            except (ImportError, AttributeError) as err:
                raise SemxError(f"scene.params.controller_factory: cannot load {self.params.controller_factory!r}: {err}") from None
        if factory is None:
            try:
                from ai2thor.controller import Controller
            except ImportError:
                raise PluginError("the ai2thor scene needs the ai2thor package: pip install 'semx-ai2thor[ai2thor]'",
                                  kind="scene", name="ai2thor") from None
            factory = Controller
        return factory(**self._controller_kwargs(scene_id))

    def _step(self, **kwargs: Any) -> Any:
        event = self.controller.step(**kwargs)
        self._event = event
        return event

    # the Scene protocol ------------------------------------------------------------------

    def load(self, scene_id: str) -> None:
        if scene_id == self.scene_id:
            return
        if scene_id not in SCENE_SETS["all"]:
            self.resolve(scene_id)
        if self.controller is None:
            self.controller = self._make_controller(scene_id)
        else:
            self.controller.reset(scene=scene_id)
        self.scene_id = scene_id
        event = self._step(action="GetReachablePositions")
        positions = event.metadata.get("actionReturn") or []
        self._reachable = [(float(p["x"]), float(p["z"])) for p in positions]
        if not self._reachable:
            raise SemxError(f"scene {scene_id!r}: GetReachablePositions returned no positions")
        objects = sorted(o["objectId"] for o in event.metadata.get("objects", []))
        self._ids = {oid: i for i, oid in enumerate(objects)}

    def reset(self, seed: int) -> Frame:
        if self.scene_id is None:
            raise SemxError("scene: load(scene_id) must be called before reset()")
        rng = np.random.default_rng(seed)
        x, z = self._reachable[int(rng.integers(len(self._reachable)))]
        yaw = float(rng.uniform(-math.pi, math.pi))
        event = self._step(action="Teleport", position={"x": x, "y": self._agent_y(), "z": z},
                           rotation={"x": 0.0, "y": unity_rotation(yaw), "z": 0.0}, horizon=0.0, standing=True)
        if not event.metadata.get("lastActionSuccess", True):
            raise SemxError(f"scene {self.scene_id!r}: Teleport to a reachable position failed: "
                            f"{event.metadata.get('errorMessage', '')}")
        return self._frame(event, collided=False)

    def _agent_y(self) -> float:
        agent = (self._event.metadata.get("agent") or {}) if self._event is not None else {}
        return float((agent.get("position") or {}).get("y", 0.9))

    def step(self, action: Action) -> Frame:
        action = Action(int(action))
        if action == Action.MOVE_FORWARD:
            event = self._step(action="MoveAhead", moveMagnitude=self.step_size)
            return self._frame(event, collided=not event.metadata.get("lastActionSuccess", True))
        if action == Action.ROTATE_LEFT:
            return self._frame(self._step(action="RotateLeft", degrees=self.rotation_deg), collided=False)
        if action == Action.ROTATE_RIGHT:
            return self._frame(self._step(action="RotateRight", degrees=self.rotation_deg), collided=False)
        raise SemxError("scene.step: the QUERY action does not move the agent; the env handles it")

    def _frame(self, event: Any, collided: bool) -> Frame:
        agent = event.metadata["agent"]
        pos, rot = agent["position"], agent["rotation"]
        self.pose = Pose(float(pos["x"]), float(pos["z"]), semx_yaw(float(rot["y"])))
        rgb = np.ascontiguousarray(event.frame, dtype=np.uint8)
        depth = np.asarray(event.depth_frame, dtype=np.float32)
        seg = np.full(depth.shape, -1, dtype=np.int32)
        for oid, mask in (getattr(event, "instance_masks", None) or {}).items():
            iid = self._ids.get(oid)
            if iid is not None:
                seg[np.asarray(mask, dtype=bool)] = iid
        meta = {o["objectId"]: o for o in event.metadata.get("objects", [])}
        h, w = seg.shape
        objects = []
        for oid, iid in self._ids.items():
            mask = seg == iid
            n = int(mask.sum())
            if n == 0:
                continue
            ys, xs = np.nonzero(mask)
            x0, y0, x1, y1 = int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1
            objects.append(VisibleObject(
                instance_id=iid, label=meta.get(oid, {}).get("objectType", oid.split("|")[0]), pixels=n,
                distance=float(np.median(depth[mask])), bbox=(x0, y0, x1, y1), total_pixels=n,
                truncated=x0 == 0 or y0 == 0 or x1 == w or y1 == h))
        return Frame(rgb=rgb, depth=depth, seg=seg, pose=self.pose, collided=bool(collided), objects=objects,
                     scene_id=self.scene_id or "", camera=self.camera)

    def top_down(self) -> TopDownMap:
        if self.scene_id is None:
            raise SemxError("scene: load(scene_id) must be called before top_down()")
        g = self.params.grid_size
        pts = np.asarray(self._reachable)
        x0, z0 = pts.min(axis=0) - g
        cols = int(math.ceil((pts[:, 0].max() + g - x0) / g)) + 1
        rows = int(math.ceil((pts[:, 1].max() + g - z0) / g)) + 1
        reachable = np.zeros((rows, cols), dtype=bool)
        for x, z in self._reachable:
            reachable[int(math.floor((z - z0) / g)), int(math.floor((x - x0) / g))] = True
        objects = [(self._ids[o["objectId"]], o["objectType"], float(o["position"]["x"]), float(o["position"]["z"]))
                   for o in self._event.metadata.get("objects", []) if o["objectId"] in self._ids]
        x1, z1 = x0 + cols * g, z0 + rows * g
        return TopDownMap(occupancy=~reachable, reachable=reachable, origin=(float(x0), float(z0)), cell_size=g,
                          objects=objects, outline=[(x0, z0), (x1, z0), (x1, z1), (x0, z1)])

    def close(self) -> None:
        if self.controller is not None:
            stop = getattr(self.controller, "stop", None)
            if callable(stop):
                stop()
            self.controller = None


def semx_yaw(rotation_y_deg: float) -> float:
    """Unity's clockwise heading about +y (0 = facing +z) → semx yaw (0 = +x, counter-clockwise)."""
    return (math.radians(90.0 - rotation_y_deg) + math.pi) % (2 * math.pi) - math.pi


def unity_rotation(yaw: float) -> float:
    return (90.0 - math.degrees(yaw)) % 360.0
