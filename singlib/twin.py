"""singlib's world in 3D: the same scenes and pushes in PyBullet, seen by a simulated depth camera.

The 2D world (``singlib.sim``) is a top-down abstraction with height layers; the paper's world is 3D PyBullet
with an overhead RGB-D camera. This module is a twin of the 2D world in the paper's engine, to measure how far
the abstraction is from 3D physics (``experiments/twin_fidelity.py``; environment.md, "3D twin"):

* **the scene** is the 2D world's: ``singlib.scene.random_scene`` (or ``explicit_scene``) draws it from the same
  seed (hug, clean-up and rejection included), and every box of the settled 2D scene is set down on a 3D table
  with the same size, height and pose; mass, friction and the time step are the ``SingulationConfig``'s;
* **the finger** is a square column of side ``finger_size`` whose lower end is at the push height h (half the
  target's height), so it hits the target and every box taller than h and passes over the others (the 2D
  world's height layers, here by geometry). It is a very heavy free body whose velocity is set every step to
  land on the planned path (``singlib.push.plan_push``'s p1 -> p2, the 2D world's quintic time law at
  ``push_speed``): a kinematic finger, as in 2D;
* **the camera** is the released code's: 0.6 m above the table's centre, looking straight down (a pinhole,
  perspective); the image covers the table exactly, at ``image_size`` pixels, so a pixel's centre ray meets the
  table at the 2D world's pixel centre. H = the table's depth minus each pixel's depth (the paper: "subtracting
  from each pixel the maximum depth value"), M = the pixels whose visible surface is the target's (the
  renderer's segmentation), V from H and M as in 2D (``singlib.observation.visual_state``);
* **the verdicts** are the 2D world's functions on the 3D state: each body's footprint as a ``Box``
  (``World3D.boxes``), then ``singlib.terminal.terminal_reason`` (3 cm singulation, fell, invalid, 15 pushes).

``Singulation3DEnv`` (the Gymnasium id ``singlib/Singulation3D-v0``) is ``singlib.SingulationEnv`` with this
world in place of the 2D one: the same arguments, spaces, rewards and info.

Needs PyBullet: ``pip install "singlib[twin]"``.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import numpy as np

try:
    import pybullet
except ImportError:                       # one line, not a traceback into an optional dependency
    raise ImportError('singlib.twin needs PyBullet: pip install "singlib[twin]"') from None

from .config import DictConfig, SingulationConfig, _const
from .env import SingulationEnv
from .geometry import Box
from .observation import edge_distances, full_state, visual_state
from .registration import TWIN_ENV_ID  # noqa: F401  (the id of Singulation3DEnv, here for its users)
from .sim import Frame, FrameRecorder, quintic


@dataclass(frozen=True)
class TwinConfig(DictConfig):
    """The constants of the 3D twin that the 2D world does not have (SI units). Everything the two worlds share
    (sizes, masses, friction, time step, push, settle, verdicts) is the ``SingulationConfig``'s."""

    kind = "twin config"

    camera_height: float = _const(0.6, "m", "code",
                                  "the depth camera's height above the table's centre, looking straight down "
                                  "(the released code's params.yml; its 640 x 480 image, fx = fy = 463 px, sees the "
                                  "table as a 386 px crop, which it resizes to 128 px)")
    camera_near: float = _const(0.3, "m", "ours", "the near clipping plane of the depth camera")
    camera_far: float = _const(1.0, "m", "ours", "the far clipping plane of the depth camera")
    height_floor: float = _const(0.001, "m", "ours",
                                 "H below this is the table (the depth buffer's rounding is ~1e-7 m; the lowest "
                                 "box is 1 cm tall)")
    substeps: int = _const(4, "count", "ours",
                           "PyBullet steps of time_step / substeps in each time_step (the finger is driven and the "
                           "settle looks once a time_step, as in 2D). With one, the finger has entered a box by up "
                           "to a step's travel where it meets it, and a free box pushed through its centre drifts "
                           "sideways and turns about three times as much (results/twin/fidelity.json, settings_probe)")
    solver_iterations: int = _const(50, "count", "ours", "PyBullet's solver iterations per substep (its default)")
    solver_residual: float = _const(1e-12, "1", "ours",
                                    "the solver stops early below this residual; PyBullet's default 1e-7 stops it "
                                    "before resting contacts converge, and boxes at rest creep "
                                    "(results/twin/fidelity.json, settings_probe)")
    table_thickness: float = _const(0.05, "m", "ours",
                                    "the table is a static box of the workspace's side, top at z = 0")
    finger_length: float = _const(0.1, "m", "ours",
                                  "the finger column's height above its lower end (taller than any box)")
    finger_mass: float = _const(1.0e4, "kg", "ours",
                                "the finger's mass: 10^4 boxes, so contacts do not slow it between the steps that "
                                "set its velocity (a kinematic finger)")

    def __post_init__(self):
        for name in ("camera_height", "camera_near", "camera_far", "height_floor", "substeps", "solver_iterations",
                     "solver_residual", "table_thickness", "finger_length", "finger_mass"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value <= 0:
                raise ValueError(f"twin config field {name!r} must be a finite number > 0, got {value!r}")
        for name in ("substeps", "solver_iterations"):
            if int(getattr(self, name)) != getattr(self, name):
                raise ValueError(f"twin config field {name!r} must be an integer, got {getattr(self, name)!r}")
        if not self.camera_near < self.camera_height < self.camera_far:
            raise ValueError(f"the table (camera_height {self.camera_height} m) must lie between the clipping planes "
                             f"camera_near {self.camera_near} and camera_far {self.camera_far} m")


def _column_major(matrix: np.ndarray) -> list[float]:
    """A 4 x 4 matrix as the 16 floats, column by column, that PyBullet's camera takes."""
    return [float(v) for v in np.asarray(matrix, dtype=float).T.ravel()]


def camera_matrices(config: SingulationConfig = SingulationConfig(), twin: TwinConfig = TwinConfig()):
    """The depth camera's view and projection matrices (16 floats each, column-major, as PyBullet takes them).

    A pinhole ``camera_height`` above the table's centre, looking down -z with +y up in the image, whose image
    covers the table exactly: the ray through the centre of pixel (row, col) meets the table (z = 0) at the 2D
    world's pixel centre (``singlib.observation``'s convention). PyBullet's software renderer samples a pixel at
    its corner, not its centre, so the frustum is moved by half a pixel in x and y (measured: with the shift, an
    axis-aligned box's pixels are exactly the 2D world's).
    """
    height, near, far = twin.camera_height, twin.camera_near, twin.camera_far
    half, shift = config.half_workspace, config.pixel_size / 2
    view = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, -height], [0, 0, 0, 1.0]])  # eye at (0, 0, height)
    left, right = (-half + shift) * near / height, (half + shift) * near / height            # the window at z = -near
    bottom, top = left, right
    projection = np.array([
        [2 * near / (right - left), 0, (right + left) / (right - left), 0],
        [0, 2 * near / (top - bottom), (top + bottom) / (top - bottom), 0],
        [0, 0, -(far + near) / (far - near), -2 * far * near / (far - near)],
        [0, 0, -1.0, 0]])
    return _column_major(view), _column_major(projection)


def yaw_of(orientation) -> float:
    """The yaw (rad) of a body's own x axis in the world: atan2 of its projection on the table."""
    matrix = np.reshape(pybullet.getMatrixFromQuaternion(orientation), (3, 3))
    return math.atan2(matrix[1, 0], matrix[0, 0])


def tilt_of(orientation) -> float:
    """The angle (rad) between a body's own z axis and the world's: 0 for a box lying as it was set down."""
    matrix = np.reshape(pybullet.getMatrixFromQuaternion(orientation), (3, 3))
    return math.acos(min(1.0, abs(matrix[2, 2])))


def footprint_box(position, orientation, half_extents) -> Box:
    """A 3D box's footprint on the table as a singlib ``Box``, for the 2D world's geometry (verdicts, push plans).

    position (3,) m, orientation a quaternion (x, y, z, w), half_extents (3,) m along the body's own axes.
    The axis closest to vertical is the box's height; the longer of the other two, projected on the table, sets
    the yaw. half_length and half_width are the box's extents along that direction and across it (a box lying on
    any face: its exact footprint; a tilted one: the rectangle that holds its shadow), half_height is half the
    height of its highest corner above the table (the height the finger and the p1 search compare with h).
    """
    matrix = np.reshape(pybullet.getMatrixFromQuaternion(orientation), (3, 3))
    extents = np.asarray(half_extents, dtype=float)
    vertical = int(np.argmax(np.abs(matrix[2])))
    flat = [k for k in range(3) if k != vertical]
    first = max(flat, key=lambda k: extents[k])          # the longer of the two (the first on a tie)
    along = matrix[:2, first]
    norm = math.hypot(*along)
    u = along / norm if norm > 1e-12 else np.array([1.0, 0.0])
    v = np.array([-u[1], u[0]])
    half_length = float(np.sum(extents * np.abs(u @ matrix[:2])))
    half_width = float(np.sum(extents * np.abs(v @ matrix[:2])))
    top = float(position[2] + np.sum(extents * np.abs(matrix[2])))
    if half_width > half_length:
        half_length, half_width, u = half_width, half_length, v
    return Box(float(position[0]), float(position[1]), math.atan2(u[1], u[0]), half_length, half_width,
               max(top, 1e-6) / 2)


class World3D(FrameRecorder):
    """The 2D world's table in PyBullet: boxes (objects[0] the target), a table, a finger, a depth camera.

    The same interface as ``singlib.sim.Simulator`` where the env uses it (``boxes``, ``obstacle_indices``,
    ``push``, ``settle``, ``target_fell``, ``frame``, recording, ``steps``), plus ``camera`` (H and M). Positions
    are metres in the world frame (origin at the table's centre, x right, y up, z up; the table top is z = 0).
    Each world has a PyBullet physics server of its own (DIRECT, headless): a new one, or ``client``, one that
    an earlier world used (connecting takes tens of milliseconds), emptied first; worlds never share state.
    """

    def __init__(self, boxes: list[Box], config: SingulationConfig = SingulationConfig(),
                 twin: TwinConfig = TwinConfig(), client: int | None = None):
        self.config, self.twin = config, twin
        self.owns_client = client is None
        self.cid = pybullet.connect(pybullet.DIRECT) if client is None else client
        cid = self.cid
        pybullet.resetSimulation(physicsClientId=cid)
        pybullet.setGravity(0, 0, -config.gravity, physicsClientId=cid)
        pybullet.setPhysicsEngineParameter(fixedTimeStep=config.time_step, numSolverIterations=twin.solver_iterations,
                                           numSubSteps=int(twin.substeps), deterministicOverlappingPairs=1,
                                           solverResidualThreshold=twin.solver_residual, physicsClientId=cid)
        half = config.half_workspace
        table_half = [half, half, twin.table_thickness / 2]
        self.table = pybullet.createMultiBody(
            0, pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=table_half, physicsClientId=cid),
            pybullet.createVisualShape(pybullet.GEOM_BOX, halfExtents=table_half, rgbaColor=[0.9, 0.9, 0.9, 1],
                                       physicsClientId=cid),
            basePosition=[0, 0, -twin.table_thickness / 2], useMaximalCoordinates=True, physicsClientId=cid)
        # PyBullet multiplies the two bodies' coefficients, as pymunk does: table x box = table_friction.
        pybullet.changeDynamics(self.table, -1, lateralFriction=config.table_friction / config.shape_friction,
                                restitution=0.0, physicsClientId=cid)
        self.bodies: list[int] = []
        self.half_extents: list[tuple[float, float, float]] = []
        self.on_table: list[bool] = []
        self._left: dict[int, Box] = {}      # the footprint of a box when it left the table
        for index, box in enumerate(boxes):
            self._add(box, target=index == 0)
        finger_half = [config.finger_size / 2, config.finger_size / 2, twin.finger_length / 2]
        self._finger_shape = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=finger_half,
                                                           physicsClientId=cid)
        self.finger: int | None = None
        """The finger's body while it is on the table (one is made for each push), else None."""
        self.finger_pose: tuple[float, float, float] | None = None
        """(x, y, yaw) of the finger in m, m, rad while it is on the table, else None."""
        self.view, self.projection = camera_matrices(config, twin)
        self.time, self.steps = 0.0, 0
        self.max_speed_seen = 0.0
        self.recording: list[Frame] | None = None
        self._frame_every, self._recorded_step = 1, 0

    def _add(self, box: Box, target: bool):
        cid, cfg = self.cid, self.config
        half = [box.half_length, box.half_width, box.half_height]
        colour = [0.85, 0.1, 0.1, 1] if target else [0.35, 0.35, 0.4, 1]
        body = pybullet.createMultiBody(
            cfg.object_mass,
            pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half, physicsClientId=cid),
            pybullet.createVisualShape(pybullet.GEOM_BOX, halfExtents=half, rgbaColor=colour, physicsClientId=cid),
            basePosition=[box.x, box.y, box.half_height],
            baseOrientation=pybullet.getQuaternionFromEuler([0, 0, box.yaw]), useMaximalCoordinates=True,
            physicsClientId=cid)
        pybullet.changeDynamics(body, -1, lateralFriction=cfg.shape_friction, restitution=0.0, linearDamping=0.0,
                                angularDamping=0.0, physicsClientId=cid)
        self.bodies.append(body)
        self.half_extents.append(tuple(half))
        self.on_table.append(True)

    def close(self):
        """Shut the world's physics server down if it made it (the world is unusable after)."""
        if self.cid is not None:
            if self.owns_client and pybullet.isConnected(physicsClientId=self.cid):
                pybullet.disconnect(physicsClientId=self.cid)
            self.cid = None

    def __del__(self):
        with contextlib.suppress(Exception):       # interpreter shutdown: pybullet may be gone already
            self.close()

    # --- state -------------------------------------------------------------------------
    def pose(self, index: int) -> tuple[tuple, tuple]:
        """Object ``index``'s (position (x, y, z) m, orientation quaternion (x, y, z, w)) now."""
        return pybullet.getBasePositionAndOrientation(self.bodies[index], physicsClientId=self.cid)

    def box(self, index: int) -> Box:
        """Object ``index``'s footprint (``footprint_box``); where it left the table if it has."""
        if not self.on_table[index]:
            return self._left[index]
        position, orientation = self.pose(index)
        return footprint_box(position, orientation, self.half_extents[index])

    def boxes(self) -> list[Box]:
        """Every object still on the table as a footprint, target first (the target always)."""
        return [self.box(i) for i in range(len(self.bodies)) if i == 0 or self.on_table[i]]

    def obstacle_indices(self) -> list[int]:
        """Indices of the obstacles still on the table."""
        return [i for i in range(1, len(self.bodies)) if self.on_table[i]]

    def _off_table(self, position) -> bool:
        half = self.config.half_workspace
        return abs(position[0]) > half or abs(position[1]) > half or position[2] < 0

    def remove(self, index: int):
        """Take object ``index`` out of the world, keeping its footprint at that moment."""
        if self.on_table[index]:
            self._left[index] = self.box(index)
            pybullet.removeBody(self.bodies[index], physicsClientId=self.cid)
            self.on_table[index] = False

    def check(self) -> bool:
        """One look at the bodies: take out those whose centre has left the table (past its edge, or below its top),
        record the peak speed, and say whether every box on the table is still (settle_speed, settle_angular_speed).

        The target is taken out too (it is falling off the table: the episode ends 'fell'), so a falling box never
        keeps a settle waiting.
        """
        cfg, cid = self.config, self.cid
        still, peak = True, 0.0
        for index, body in enumerate(self.bodies):
            if not self.on_table[index]:
                continue
            position, _ = pybullet.getBasePositionAndOrientation(body, physicsClientId=cid)
            if self._off_table(position):
                self.remove(index)
                continue
            linear, angular = pybullet.getBaseVelocity(body, physicsClientId=cid)
            speed = math.hypot(*linear)
            peak = max(peak, speed)
            if still:
                still = speed <= cfg.settle_speed and math.hypot(*angular) <= cfg.settle_angular_speed
        self.max_speed_seen = max(self.max_speed_seen, peak)
        return still

    def remove_fallen(self) -> list[int]:
        """Take out every obstacle whose centre has left the table; returns their indices."""
        fallen = [i for i in self.obstacle_indices() if self._off_table(self.pose(i)[0])]
        for i in fallen:
            self.remove(i)
        return fallen

    def target_fell(self) -> bool:
        """True when the target's centre has left the table (past an edge, or below the table's top)."""
        return not self.on_table[0] or self._off_table(self.pose(0)[0])

    def deepest_penetration(self) -> float:
        """The deepest interpenetration (m) of two bodies on the table (boxes, the table, the finger), 0 if none."""
        bodies = [b for b, on in zip(self.bodies, self.on_table, strict=True) if on] + [self.table]
        bodies += [self.finger] if self.finger is not None else []
        deepest = 0.0
        for i, a in enumerate(bodies):
            for b in bodies[i + 1:]:
                for point in pybullet.getClosestPoints(a, b, 0.0, physicsClientId=self.cid):
                    deepest = max(deepest, -point[8])
        return deepest

    def frame(self, time: float | None = None) -> Frame:
        """The boxes' footprints and the finger's pose now, as a ``singlib.sim.Frame`` (for the 2D drawings)."""
        return Frame(self.time if time is None else time, tuple(self.boxes()), self.finger_pose)

    # --- time ------------------------------------------------------------------------------------
    def step(self, n: int = 1):
        """Advance the physics by n steps of time_step."""
        dt = self.config.time_step
        for _ in range(n):
            pybullet.stepSimulation(physicsClientId=self.cid)
            self.time += dt
            self.steps += 1
            if self.recording is not None and self.steps % self._frame_every == 0:
                self.recording.append(self.frame())
                self._recorded_step = self.steps

    def settle(self, timeout: float | None = None) -> bool:
        """Step until every box on the table is still, or ``timeout`` s (default settle_timeout) have passed.

        The 2D world's rule (settle_speed, settle_angular_speed, looked at every settle_check_every steps) without
        its overlap rule: PyBullet's contacts keep resting boxes apart. Returns True if the scene settled in time.
        """
        cfg = self.config
        timeout = cfg.settle_timeout if timeout is None else timeout
        max_steps = math.ceil(timeout / cfg.time_step)
        done = 0
        while True:
            if self.check():
                return True
            if done >= max_steps:
                return False
            self.step(cfg.settle_check_every)
            done += cfg.settle_check_every

    def push(self, p1, p2) -> int:
        """Drive the finger from p1 to p2 ((2,) m each) at the push height, with the 2D world's time law.

        The push height h is half the target's height now (``plan_push``'s). The finger, a square column aligned
        with the push whose lower end is at h, appears at p1, moves along the segment with the quintic law at
        push_speed mean speed (the same number of steps as in 2D), and leaves. Each step its velocity is set so
        that it lands on the path (gravity included): it is not slowed by what it pushes. Returns the steps taken.
        """
        cfg, cid = self.config, self.cid
        p1, p2 = np.asarray(p1, dtype=float), np.asarray(p2, dtype=float)
        stroke = p2 - p1
        length = float(np.hypot(*stroke))
        n = max(1, math.ceil(length / cfg.push_speed / cfg.time_step))
        yaw = math.atan2(stroke[1], stroke[0]) if length > 0 else 0.0
        z = self.box(0).half_height + self.twin.finger_length / 2          # the lower end at h
        dt, n_sub = cfg.time_step, int(self.twin.substeps)
        # Gravity takes g dt / n_sub off the velocity before each substep moves the body: over a step that is
        # g dt^2 (n_sub + 1) / (2 n_sub) of height, given back in the velocity set before it.
        lift = cfg.gravity * dt * (n_sub + 1) / (2 * n_sub)
        self.finger = pybullet.createMultiBody(
            self.twin.finger_mass, self._finger_shape, -1, basePosition=[p1[0], p1[1], z],
            baseOrientation=pybullet.getQuaternionFromEuler([0, 0, yaw]), useMaximalCoordinates=True,
            physicsClientId=cid)
        pybullet.changeDynamics(self.finger, -1, lateralFriction=cfg.shape_friction, restitution=0.0,
                                linearDamping=0.0, angularDamping=0.0, physicsClientId=cid)
        self.finger_pose = (float(p1[0]), float(p1[1]), yaw)
        try:
            for k in range(n):
                aim = p1 + quintic((k + 1) / n) * stroke
                (x, y, height), _ = pybullet.getBasePositionAndOrientation(self.finger, physicsClientId=cid)
                velocity = [(aim[0] - x) / dt, (aim[1] - y) / dt, (z - height) / dt + lift]
                pybullet.resetBaseVelocity(self.finger, velocity, [0, 0, 0], physicsClientId=cid)
                self.finger_pose = (float(aim[0]), float(aim[1]), yaw)
                self.step()
                if k % cfg.settle_check_every == 0:
                    self.check()
        finally:
            pybullet.removeBody(self.finger, physicsClientId=cid)       # the finger leaves
            self.finger, self.finger_pose = None, None
        return n

    # --- the camera -------------------------------------------------------------------------------
    def camera(self) -> tuple[np.ndarray, np.ndarray]:
        """H and M from the depth camera (PyBullet's software renderer).

        Returns H (image_size, image_size) float32, the height (m) of the visible surface over each pixel (the
        table's depth minus the pixel's depth; 0 below ``height_floor``), and M (same shape) bool, the pixels whose
        visible surface is the target's. Rows grow with -y and columns with +x, as in ``singlib.observation``.
        """
        n, twin = self.config.image_size, self.twin
        _, _, _, depth, segmentation = pybullet.getCameraImage(
            n, n, self.view, self.projection, renderer=pybullet.ER_TINY_RENDERER, physicsClientId=self.cid)
        depth = np.reshape(np.asarray(depth, dtype=np.float64), (n, n))
        segmentation = np.reshape(np.asarray(segmentation), (n, n))
        near, far = twin.camera_near, twin.camera_far
        distance = far * near / (far - (far - near) * depth)               # the depth buffer, linearised (m)
        heights = twin.camera_height - distance
        heights[heights < twin.height_floor] = 0.0
        mask = segmentation == self.bodies[0] if self.on_table[0] else np.zeros((n, n), bool)
        return heights.astype(np.float32), mask


class Singulation3DEnv(SingulationEnv):
    """``singlib/Singulation3D-v0``: ``singlib/Singulation-v0``'s task in the 3D twin (``singlib.twin``).

    The same arguments (plus ``twin``, a ``TwinConfig``), action and observation spaces, rewards, endings and
    info keys as ``singlib.SingulationEnv`` (``help(singlib.SingulationEnv)``). What differs:

    * the scene is drawn by the 2D world from the seed (or built from ``options["objects"]``) and then set down
      in 3D and settled there (``info["scene"]["settled"]`` is the 3D settle's);
    * pushes are played in PyBullet (``World3D.push``); boxes can tip, slide and fall off the table's edge;
    * H, M and V come from the depth camera (``World3D.camera``): perspective, so a box's top is seen a little
      farther from the table's centre than its footprint and its inner sides are seen too; the full state, the
      edge distances and the verdicts from the 3D bodies' footprints (``footprint_box``);
    * ``render()`` draws the 3D state's footprints top-down, as the 2D env draws its own.

    Needs PyBullet (``pip install "singlib[twin]"``); slower than the 2D world (``results/twin/fidelity.json``,
    "cost", measured side by side). Pickled, it replays its episode like the 2D env.
    """

    def __init__(self, config: SingulationConfig | None = None, reward: str = "sparse",
                 render_mode: str | None = None, render_size: int = 384, observation: str = "image",
                 record_frames: bool = False, info_maps: bool = True, twin: TwinConfig | None = None):
        self._client = None                           # this env's PyBullet physics server, made at the first reset
        self.twin = twin if twin is not None else TwinConfig()
        if not isinstance(self.twin, TwinConfig):
            raise ValueError(f"twin must be a singlib.twin.TwinConfig, got {type(self.twin).__name__}")
        super().__init__(config=config, reward=reward, render_mode=render_mode, render_size=render_size,
                         observation=observation, record_frames=record_frames, info_maps=info_maps)

    def _start(self, objects, scene_rng: np.random.Generator) -> dict:
        """The 2D world draws (or builds) the scene; its settled boxes are set down in 3D and settled there."""
        if isinstance(getattr(self, "sim", None), World3D):
            self.sim.cid = None                       # the next world takes the physics server over
        facts = super()._start(objects, scene_rng)
        flat = self.sim
        if self._client is None or not pybullet.isConnected(physicsClientId=self._client):
            self._client = pybullet.connect(pybullet.DIRECT)
        self.sim = World3D(flat.boxes(), self.config, self.twin, client=self._client)
        # PyBullet's bodies start at rest: one check interval of physics lets the contacts act before the settle
        # looks at the velocities (it would otherwise end at once).
        self.sim.step(self.config.settle_check_every)
        facts = {**facts, "settled": self.sim.settle()}
        self.sim.remove_fallen()
        self._see(self.sim.boxes())
        return facts

    def _see(self, boxes, exact: dict | None = None):
        """The views of a 3D state: H and M from the depth camera, V from them, the full state and the edge
        distances from the footprints (through the sensor, as in 2D). The 2D draw's own look (and ``exact``,
        the 2D views) is skipped."""
        if not isinstance(self.sim, World3D):
            return
        heights, mask = self.sim.camera()
        exact = {"heightmap": heights, "target_mask": mask, "visual_state": visual_state(heights, mask),
                 "full_state": full_state(boxes, self.config), "edge_distances": edge_distances(boxes[0], self.config)}
        self._exact_visual_state, self._views = exact["visual_state"], self._sensor(exact)

    def close(self):
        """Shut the physics server down (and the window of ``render_mode="human"``); a later reset starts another."""
        if self._client is not None and pybullet.isConnected(physicsClientId=self._client):
            pybullet.disconnect(physicsClientId=self._client)
        self._client = None
        super().close()

    def __del__(self):
        with contextlib.suppress(Exception):       # interpreter shutdown: pybullet may be gone already
            self.close()

    def __getstate__(self) -> dict:
        state = super().__getstate__()
        state.pop("_client", None)                    # a physics server is this process's; the copy makes its own
        return state

    def __setstate__(self, state: dict) -> None:
        self._client = None
        super().__setstate__(state)
