"""The simulated table-top: builds a scene description into MuJoCo and runs it.

A :class:`TableTop` owns one compiled scene (arena + arm + the scene's cups and
bins), steps it at the control rate with the joint command ramped across physics
substeps, renders the top-down camera and reports ground truth per object. What
counts as success is judged from that ground truth in :mod:`lcil.sim.checks`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import mujoco
import numpy as np
from dm_control import mjcf

from lcil.scene.objects import ObjectSpec, SceneError, SceneSpec, Shape
from lcil.scene.object_table import build_table
from lcil.scene.robot import MAX_OPENING, NATURAL_YAW_OFFSET, REST_POSTURE, grasp_turn
from lcil.sim import checks
from lcil.sim.entities import Bin, Cup, Distractor, TableArena, graspable
from lcil.sim.ik import ArmIK, gripper_down
from lcil.sim.panda import DEFAULT_VISUAL, Panda
from lcil.sim.render import OffscreenRenderer
from lcil.sim.views import add_views
from lcil.sim.world import apply_world

__all__ = ["CameraConfig", "ObjectState", "TableTop", "HOME_TCP", "HOME_YAW"]

# Home: hand high above the robot's base, outside the camera's view of the workspace.
HOME_TCP = np.array([0.20, 0.0, 0.42])
SPARE_PARKING = (1.6, 1.2)  # where spare cups wait: on the table plane, out of reach and out of view
HOME_YAW = NATURAL_YAW_OFFSET  # the closing axis at home, reaching along +x
SETTLE_SECONDS = 0.3
# The depth camera's noise: a stereo sensor's error grows with the square of the range;
# 2 mm at 1 m (a D4xx-class camera's well-lit figure) is 3.9 mm at the top camera's
# 1.4 m. Its readings come in millimetre steps.
DEPTH_NOISE = 0.002  # metres of standard deviation per square metre of range
DEPTH_STEP = 0.001
DEPTH_NOISE_STREAM = 7  # the scene seed's stream for the depth camera's noise


@dataclass(frozen=True)
class CameraConfig:
    """Top-down camera image size (rows x columns)."""

    height: int = 240
    width: int = 320

    def __post_init__(self) -> None:
        if not (16 <= self.height <= 640 and 16 <= self.width <= 640):
            raise SceneError(f"camera size must be within 16..640 pixels per side; got {self.height}x{self.width}")


@dataclass(frozen=True)
class ObjectState:
    """Ground truth for one object at one instant."""

    spec: ObjectSpec
    position: np.ndarray  # (3,) body origin: bottom centre of a cup or a bin
    xmat: np.ndarray  # (3, 3)
    bbox: np.ndarray  # (4,) x1, y1, x2, y2 in [0, 1] image coordinates (x right, y down)

    @property
    def yaw(self) -> float | None:
        """The yaw a grasp must follow, as the object lies now (a push may have turned
        it): a block's long side's direction in the base frame; None for round objects
        and bins (a bin's action point names the slot)."""
        if not self.spec.shape.turns:
            return None
        return math.atan2(self.xmat[1, 0], self.xmat[0, 0])


class TableTop:
    """One compiled scene, ready to step and render."""

    def __init__(
        self,
        scene: SceneSpec,
        camera: CameraConfig | None = None,
        fps: int = 10,
        visual: str = DEFAULT_VISUAL,
        spare_cups: tuple[str, ...] = (),
        views: tuple[str, ...] = (),
    ):
        """``spare_cups``: colours of cups built off the table, out of every query and
        out of view, that :meth:`add_cup` can bring in mid-command (a perturbation).
        ``views``: extra cameras (:data:`lcil.sim.views.VIEWS`) that :meth:`render` can
        show beside the top one, at the same image size."""
        self.scene = scene
        self.camera = camera or CameraConfig()
        self.fps = fps
        self.arena = TableArena()
        self.arm = Panda(visual=visual)
        self.arena.attach(self.arm)
        self._cup_entities: dict[int, Cup] = {}
        self._bin_entities: dict[int, Bin] = {}
        world = scene.world  # how the scene looks (lcil.scene.world); None: the thesis world
        apply_world(self.arena, world)
        for i, obj in enumerate(scene.objects):
            rgb = None if world is None else world.shade(i)
            if obj.graspable:
                entity = graspable(obj, name=f"{obj.type}{i}", rgb=rgb)
                frame = self.arena.add_free_entity(entity)
                self._cup_entities[i] = entity
            else:
                entity = Bin(obj.color, name=f"bin{i}", rgb=rgb, size=obj.size)
                frame = self.arena.attach(entity)
                self._bin_entities[i] = entity
            frame.pos = [obj.x, obj.y, 0.0]
            frame.quat = [math.cos(obj.yaw / 2), 0.0, 0.0, math.sin(obj.yaw / 2)]
        self._distractors: list[Distractor] = []
        for k, d in enumerate(() if world is None else world.clutter):
            entity = Distractor(d, name=f"distractor{k}")
            frame = self.arena.attach(entity)
            frame.pos = [d.x, d.y, 0.0]
            frame.quat = [math.cos(d.yaw / 2), 0.0, 0.0, math.sin(d.yaw / 2)]
            self._distractors.append(entity)
        self._spares: list[tuple[str, Cup]] = []
        for k, color in enumerate(spare_cups):
            entity = Cup(color, name=f"spare{k}")
            frame = self.arena.add_free_entity(entity)
            frame.pos = [SPARE_PARKING[0], SPARE_PARKING[1] + 0.15 * k, 0.0]
            self._spares.append((color, entity))

        view_cameras = add_views(self.arena, self.arm, views)
        self.views = tuple(view_cameras)

        self.physics = mjcf.Physics.from_mjcf_model(self.arena.mjcf_model)
        self.model: mujoco.MjModel = self.physics.model.ptr
        self.data: mujoco.MjData = self.physics.data.ptr
        self.control_dt = 1.0 / fps
        self.substeps = int(round(self.control_dt / self.model.opt.timestep))
        if abs(self.substeps * self.model.opt.timestep - self.control_dt) > 1e-9:
            raise ValueError(f"fps {fps} is not a whole number of {self.model.opt.timestep} s physics steps")

        bind = self.physics.bind
        self._arm_qpos = np.array(bind(self.arm.joints).qposadr).ravel()
        self._finger_qpos = np.array(bind(self.arm.finger_joints).qposadr).ravel()
        self._arm_act = np.array(bind(self.arm.actuators).element_id).ravel()
        self._grip_act = int(bind(self.arm.gripper_actuator).element_id)
        self._tcp_site = int(bind(self.arm.tcp).element_id)
        self._pad_geoms = set(np.array(bind(self.arm.pads).element_id).ravel().tolist())
        self._cam_id = int(bind(self.arena.top_camera).element_id)
        self._view_ids = {name: int(bind(camera).element_id) for name, camera in view_cameras.items()}
        self._body_ids = {
            i: self._root_body_id(e) for i, e in {**self._cup_entities, **self._bin_entities}.items()
        }
        self._cup_geoms = {
            i: set(np.array(bind(e.mjcf_model.find_all("geom")).element_id).ravel().tolist())
            for i, e in self._cup_entities.items()
        }
        self._spare_bodies = [(color, self._root_body_id(e), e) for color, e in self._spares]
        arm_joint_names = [j.full_identifier for j in self.arm.joints]
        self.ik = ArmIK(self.model, self.arm.tcp.full_identifier, arm_joint_names, REST_POSTURE)
        self.home_q = self.ik.solve(HOME_TCP, gripper_down(HOME_YAW), REST_POSTURE)
        self._renderer: OffscreenRenderer | None = None
        self._depth_noise: np.random.Generator | None = None
        self.reset()

    def _root_body_id(self, entity) -> int:
        # The attachment frame is the entity's root body in the compiled model.
        frame = mjcf.get_attachment_frame(entity.mjcf_model)
        return int(self.physics.bind(frame).element_id)

    # -- episode control -------------------------------------------------------------

    def reset(self) -> None:
        """Arm at home with the gripper open, objects at their scene poses, settled."""
        self.physics.reset()
        self.data.qpos[self._arm_qpos] = self.home_q
        self.data.qpos[self._finger_qpos] = MAX_OPENING / 2
        self.data.ctrl[self._arm_act] = self.home_q
        self.data.ctrl[self._grip_act] = 1.0  # fully open
        mujoco.mj_forward(self.model, self.data)
        for _ in range(int(SETTLE_SECONDS / self.model.opt.timestep)):
            mujoco.mj_step(self.model, self.data)

    @property
    def command(self) -> np.ndarray:
        """The current actuator targets as an action: 7 joint angles + gripper width."""
        return np.concatenate([self.data.ctrl[self._arm_act], [MAX_OPENING * self.data.ctrl[self._grip_act]]]).astype(
            np.float32
        )

    def state(self) -> np.ndarray:
        """Robot state: 7 joint angles (rad) + the width between the fingers (m)."""
        q = self.data.qpos[self._arm_qpos]
        opening = self.data.qpos[self._finger_qpos].sum()
        return np.concatenate([q, [opening]]).astype(np.float32)

    def step(self, action: np.ndarray) -> None:
        """Move the actuator targets to ``action`` over one control period.

        The targets ramp linearly across the physics substeps: jumping them at once
        kicks the arm and shakes the grasp.
        """
        action = np.asarray(action, dtype=float)
        if action.shape != (8,):
            raise ValueError(f"action must have shape (8,): 7 joint targets + gripper width; got {action.shape}")
        start = self.command.astype(float)
        target = action.copy()
        target[:7] = np.clip(target[:7], self.ik.lower, self.ik.upper)
        target[7] = np.clip(target[7], 0.0, MAX_OPENING)
        for k in range(1, self.substeps + 1):
            u = start + (target - start) * (k / self.substeps)
            self.data.ctrl[self._arm_act] = u[:7]
            self.data.ctrl[self._grip_act] = u[7] / MAX_OPENING  # the hand's ctrl: width over its stroke
            mujoco.mj_step(self.model, self.data)

    def settle(self, seconds: float) -> None:
        """Hold the current command for ``seconds``."""
        for _ in range(int(round(seconds / self.model.opt.timestep))):
            mujoco.mj_step(self.model, self.data)

    # -- sensing ---------------------------------------------------------------------

    def render(self, view: str | None = None) -> np.ndarray:
        """The top-down RGB image (or that of the extra camera ``view``), (height, width, 3) uint8."""
        if view is not None and view not in self._view_ids:
            raise ValueError(f"this scene was built without the {view!r} camera (views: {', '.join(self.views) or 'none'})")
        return self._ensure_renderer().render(self.data, self._cam_id if view is None else self._view_ids[view])

    def depth(self, noise: bool = True) -> np.ndarray:
        """The top camera's depth image (:meth:`render`'s pixels), (height, width) float32
        metres along the view axis: what an RGB-D camera in its place would measure.
        ``noise``: a depth sensor's (:data:`DEPTH_NOISE`, rounded to its millimetre
        steps), drawn afresh on every call from a stream of the scene's seed; off, the
        simulator's exact depth."""
        exact = self._ensure_renderer().render_depth(self.data, self._cam_id)
        if not noise:
            return exact
        if self._depth_noise is None:
            self._depth_noise = np.random.default_rng(np.random.SeedSequence([self.scene.seed or 0, DEPTH_NOISE_STREAM]))
        sigma = DEPTH_NOISE * exact.astype(np.float64) ** 2
        noisy = exact + sigma * self._depth_noise.standard_normal(exact.shape)
        return (np.round(noisy / DEPTH_STEP) * DEPTH_STEP).astype(np.float32)

    def calibration(self):
        """The top camera's intrinsics and pose (:class:`lcil.sim.camera.Calibration`) in this scene's world."""
        from lcil.sim.camera import scene_camera

        return scene_camera(self.camera.height, self.camera.width, self.scene.world)

    def table_calibration(self):
        """The camera the object table's boxes and points are in: the top camera at its
        nominal pose (:mod:`lcil.scene.table_frame`), whatever this world did to it."""
        from lcil.sim.camera import top_camera

        return top_camera(self.camera.height, self.camera.width)

    @functools.cached_property
    def _camera_moved(self) -> bool:
        """Whether the world moved the camera (then the table's frame is not the image's)."""
        from lcil.scene.table_frame import same_camera

        return not same_camera(self.calibration(), self.table_calibration())

    def _ensure_renderer(self) -> OffscreenRenderer:
        """The offscreen renderer, made on first use (a scene that is never looked at needs no GL context)."""
        if self._renderer is None:
            self._renderer = OffscreenRenderer(self.model, self.camera.height, self.camera.width)
        return self._renderer

    def segmentation(self) -> np.ndarray:
        """What each pixel of :meth:`render` shows, (height, width) int16: scene object i
        as i (cups and bins), distractor k as -2 - k, anything else (table, arm) -1.
        The labels a learned detector trains on: the simulator knows every pixel."""
        geoms = self._ensure_renderer().segment(self.data, self._cam_id)
        lookup = np.full(self.model.ngeom + 1, -1, dtype=np.int16)  # index -1 (no geom) -> -1
        entities = [(i, e) for i, e in {**self._cup_entities, **self._bin_entities}.items()]
        entities += [(-2 - k, e) for k, e in enumerate(self._distractors)]
        for label, entity in entities:
            ids = np.array(self.physics.bind(entity.mjcf_model.find_all("geom")).element_id).ravel()
            lookup[ids] = label
        return lookup[geoms]

    def tcp_position(self) -> np.ndarray:
        return self.data.site_xpos[self._tcp_site].copy()

    def object_state(self, index: int) -> ObjectState:
        spec = self.scene.objects[index]
        body = self._body_ids[index]
        pos = self.data.xpos[body].copy()
        xmat = self.data.xmat[body].reshape(3, 3).copy()
        return ObjectState(spec, pos, xmat, self.project_bbox(spec.shape, pos, xmat))

    def objects(self) -> list[ObjectState]:
        return [self.object_state(i) for i in range(len(self.scene.objects))]

    def free_objects(self) -> list[tuple[int, ObjectState]]:
        """(index, state) of the bins and of the graspables outside every bin.

        This is what the object table lists: a cup put away in a bin is part of the
        bin's contents, not a candidate for the next pick (and, in the bin's own
        colour, the camera cannot tell it from the bin).
        """
        out = []
        for i, o in enumerate(self.scene.objects):
            if o.graspable and any(checks.cup_within_bin(self, i, b) for b in self.scene.bins):
                continue
            out.append((i, self.object_state(i)))
        return out

    def cup_touches_pads(self, index: int) -> set[int]:
        """Ids of the gripper pads currently in contact with cup ``index``."""
        cup = self._cup_geoms[index]
        touching = set()
        for c in self.data.contact[: self.data.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            if g1 in cup and g2 in self._pad_geoms:
                touching.add(g2)
            elif g2 in cup and g1 in self._pad_geoms:
                touching.add(g1)
        return touching

    def project(self, points: np.ndarray, table_frame: bool = False) -> np.ndarray:
        """World points (N, 3) -> image coordinates (N, 2) as (column, row) pixels: of the
        image rendered, or (``table_frame``) of the nominal camera's, the object table's
        frame (:mod:`lcil.scene.table_frame`; the same where the camera has not moved)."""
        if table_frame and self._camera_moved:
            return self.table_calibration().project(points)
        cam_pos = self.data.cam_xpos[self._cam_id]
        cam_rot = self.data.cam_xmat[self._cam_id].reshape(3, 3)
        local = (points - cam_pos) @ cam_rot  # camera frame; it looks along -z
        f = 0.5 * self.camera.height / math.tan(math.radians(self.model.cam_fovy[self._cam_id]) / 2)
        depth = -local[:, 2]
        col = 0.5 * self.camera.width + f * local[:, 0] / depth
        row = 0.5 * self.camera.height - f * local[:, 1] / depth
        return np.stack([col, row], axis=1)

    def project_bbox(self, shape: Shape, pos: np.ndarray, xmat: np.ndarray, table_frame: bool = False) -> np.ndarray:
        """Tight box around the outline of an object of ``shape``, projected and normalised
        to [0, 1] (in the table's frame with ``table_frame``, as :meth:`project`)."""
        points = shape.outline() @ xmat.T + pos
        pix = self.project(points, table_frame)
        size = np.array([self.camera.width, self.camera.height], dtype=float)
        lo = np.clip(pix.min(axis=0) / size, 0.0, 1.0)
        hi = np.clip(pix.max(axis=0) / size, 0.0, 1.0)
        return np.array([lo[0], lo[1], hi[0], hi[1]])

    # -- object queries used by the expert and the success checks ---------------------

    def object_table(self) -> tuple[np.ndarray, list[int]]:
        """The object table F from ground truth, and the scene object of each filled slot."""
        free = self.free_objects()
        boxes = [self.project_bbox(o.spec.shape, o.position, o.xmat, table_frame=True) for _, o in free]
        table, order = build_table(
            [o.spec.class_id for _, o in free], boxes, [self.action_point(i, table_frame=True) for i, _ in free],
            [o.spec.size for _, o in free],
            [None if o.yaw is None else grasp_turn(float(o.position[0]), float(o.position[1]), o.yaw) for _, o in free],
        )
        return table, [free[k][0] for k in order]

    def free_slot(self, bin_index: int, ignore: int | None = None) -> int | None:
        """The free slot of the bin nearest the robot's base (the expert's choice), or
        None when all four hold an object. An object held above the bin does not count,
        nor object ``ignore`` (the one being put there, wherever it is)."""
        b = self.scene.objects[bin_index]
        held = [self.object_state(i).position for i in self.scene.graspables if i != ignore]
        near = 0.8 * b.shape.slot_offset
        free = []
        for slot in range(4):
            x, y = b.bin_slot_xy(slot)
            if all(math.hypot(c[0] - x, c[1] - y) > near or c[2] > 0.02 for c in held):
                free.append((math.hypot(x, y), slot))
        return min(free)[1] if free else None

    def action_point(self, index: int, table_frame: bool = False) -> np.ndarray:
        """Where the gripper acts on an object, in normalised image coordinates (of the
        table's frame with ``table_frame``): a graspable's box centre; the table-level
        centre of a bin's next free slot (its centre if full)."""
        o = self.object_state(index)
        if o.spec.graspable:
            box = self.project_bbox(o.spec.shape, o.position, o.xmat, table_frame) if table_frame else o.bbox
            return np.array([(box[0] + box[2]) / 2, (box[1] + box[3]) / 2])
        slot = self.free_slot(index)
        x, y = o.spec.bin_slot_xy(slot) if slot is not None else (o.spec.x, o.spec.y)
        col, row = self.project(np.array([[x, y, 0.0]]), table_frame)[0]
        return np.array([col / self.camera.width, row / self.camera.height])

    # -- moving objects (perturbations: lcil.sim.perturb) -----------------------------

    def move_cup(self, index: int, x: float, y: float) -> None:
        """Put graspable ``index`` upright at (x, y) on the table, unturned, at rest (its
        scene pose follows: "nearest the gripper's home" is judged where it was put down)."""
        from dataclasses import replace

        self._set_free_body(self._body_ids[index], x, y)
        objects = list(self.scene.objects)
        objects[index] = replace(objects[index], x=float(x), y=float(y), yaw=0.0)
        self.scene = replace(self.scene, objects=tuple(objects))

    def move_bin(self, index: int, dx: float, dy: float) -> None:
        """Shift bin ``index`` by (dx, dy) on the table, with the cups standing in it."""
        from dataclasses import replace

        inside = [c for c in self.scene.graspables if checks.cup_within_bin(self, c, index) and self.object_state(c).position[2] < 0.02]
        body = self._body_ids[index]
        self.model.body_pos[body, :2] += (dx, dy)
        spec = self.scene.objects[index]
        objects = list(self.scene.objects)
        objects[index] = replace(spec, x=spec.x + dx, y=spec.y + dy)
        self.scene = replace(self.scene, objects=tuple(objects))
        for c in inside:
            p = self.object_state(c).position
            self.move_cup(c, p[0] + dx, p[1] + dy)
        mujoco.mj_forward(self.model, self.data)

    def add_cup(self, color: str, x: float, y: float) -> int:
        """Bring a spare cup of ``color`` onto the table at (x, y); its new scene index."""
        from dataclasses import replace

        k = next((k for k, (c, _, _) in enumerate(self._spare_bodies) if c == color), None)
        if k is None:
            raise ValueError(f"no spare {color} cup was built into this scene (spare_cups)")
        _, body, entity = self._spare_bodies.pop(k)
        index = len(self.scene.objects)
        self.scene = replace(self.scene, objects=(*self.scene.objects, ObjectSpec("cup", color, float(x), float(y))))
        self._body_ids[index] = body
        self._cup_entities[index] = entity
        self._cup_geoms[index] = set(np.array(self.physics.bind(entity.mjcf_model.find_all("geom")).element_id).ravel().tolist())
        self._set_free_body(body, x, y)
        return index

    def _set_free_body(self, body: int, x: float, y: float) -> None:
        joint = int(self.model.body_jntadr[body])
        if joint < 0 or self.model.jnt_type[joint] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError(f"body {body} is not a free body")
        q, v = int(self.model.jnt_qposadr[joint]), int(self.model.jnt_dofadr[joint])
        self.data.qpos[q : q + 7] = [x, y, 0.0005, 1.0, 0.0, 0.0, 0.0]
        self.data.qvel[v : v + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
