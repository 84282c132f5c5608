"""The world: a top-down pymunk table with boxes that have heights, and a finger.

Seen from above, the table is a plane without gravity; what gravity does in 3D
is done here by *table friction*: every box is tied to the static body by a
``PivotJoint`` (linear) and a ``GearJoint`` (angular) with ``max_bias = 0``
(they only ever brake, never pull back) and a ``max_force`` equal to the
Coulomb friction ``mu * m * g`` (torque ``mu * m * g * r_eff``).

**Height layers.** Every box has a height. The finger pushes at a height h
(half the target's height); pymunk shape filters make it collide with the
target and with obstacles taller than h only. Boxes always collide with each
other.

**Units.** The public interface is in metres, seconds, kilograms and radians.
pymunk works in millimetres internally (``MM`` per metre), because its
tolerances (``collision_slop`` = 0.1) assume numbers of order one or more.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk
from pymunk._chipmunk import lib as chipmunk

from .config import SingulationConfig
from .geometry import Box, effective_friction_radius, penetration_depths, rectangles_of

MM = 1000.0
"""pymunk length units per metre."""

# Collision categories (bit masks) of the height layers.
TARGET_LAYER, TALL_LAYER, SHORT_LAYER, FINGER_LAYER = 1, 2, 4, 8
ALL_OBJECTS = TARGET_LAYER | TALL_LAYER | SHORT_LAYER

FRAME_RATE = 24.0
"""Frames per simulated second of a recorded push (every 10th physics step at 240 Hz)."""

# The hot loops of a push (the finger's stroke, the settle test, every physics step) read and write the bodies
# through Chipmunk's C functions (pymunk's ``_chipmunk.lib``) on the C handles pymunk keeps (``body._body``,
# ``space._space``), not through pymunk's properties: ``body.position`` builds a Vec2d (~2 us), the C getter
# returns the same two doubles in ~0.3 us; ``space.step(dt)`` adds ~1 us of bookkeeping (for callbacks, which
# this world does not use) around ``cpSpaceStep``. The numbers are the very same doubles either way.


def quintic(tau):
    """Minimum-jerk time law s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1], zero speed at both ends.

    tau: a float or an array of them (each element computed alike)."""
    return tau * tau * tau * (10 + tau * (-15 + 6 * tau))


@dataclass
class SimObject:
    """A box in the simulator: its pymunk parts and its (constant) half-extents in metres."""

    body: pymunk.Body
    shape: pymunk.Poly
    joints: tuple
    half_length: float
    half_width: float
    half_height: float
    on_table: bool = True

    def box(self) -> Box:
        """The object's current footprint pose as a Box (metres, radians)."""
        handle = self.body._body
        position = chipmunk.cpBodyGetPosition(handle)
        return Box(position.x / MM, position.y / MM, chipmunk.cpBodyGetAngle(handle), self.half_length,
                   self.half_width, self.half_height)


@dataclass(frozen=True)
class Frame:
    """The table at one instant of a recorded push, for animations.

    time: simulated time (s) since the simulator was built.
    boxes: every box on the table at that instant, target first (metres, radians).
    finger: the finger's pose (x, y, yaw) in m, m, rad while it is on the table, else None.
    """

    time: float
    boxes: tuple[Box, ...]
    finger: tuple[float, float, float] | None


class FrameRecorder:
    """Recording for a world with ``frame()``, ``steps`` (its physics step counter) and ``config.time_step``: the
    2D ``Simulator`` and the 3D twin's ``World3D``. The world's ``step`` appends a frame on the interval."""

    recording: list | None = None

    def start_recording(self, frame_rate: float = FRAME_RATE):
        """Record a Frame now and then one every 1 / frame_rate simulated seconds until ``stop_recording``.

        The interval is a whole number of physics steps, round(1 / (frame_rate * time_step)), counted on the
        world's step counter, so frames are evenly spaced in simulated time. Recording only reads
        poses: the physics and its results are the same with it on or off.
        """
        if not frame_rate > 0:
            raise ValueError(f"frame_rate must be positive (frames per simulated second), got {frame_rate!r}")
        self._frame_every = max(1, round(1.0 / (frame_rate * self.config.time_step)))
        self.recording = [self.frame()]
        self._recorded_step = self.steps

    def stop_recording(self) -> list[Frame]:
        """End the recording and return its frames; the last one is the state now (even off the interval)."""
        if self.recording is None:
            raise RuntimeError("stop_recording() without start_recording()")
        frames, self.recording = self.recording, None
        if self._recorded_step != self.steps:
            frames.append(self.frame())
        return frames


class Simulator(FrameRecorder):
    """A table with boxes; objects[0] is the target.

    All positions are metres in the world frame (origin at the table centre,
    x right, y up).
    """

    def __init__(self, config: SingulationConfig = SingulationConfig()):
        self.config = config
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.space.iterations = config.solver_iterations
        self.objects: list[SimObject] = []
        self.time = 0.0
        self.steps = 0
        self.push_height = math.inf
        self.finger_body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        side = config.finger_size * MM
        self.finger = pymunk.Poly.create_box(self.finger_body, (side, side))
        self.finger.friction = config.shape_friction
        self.finger.filter = pymunk.ShapeFilter(categories=FINGER_LAYER, mask=TARGET_LAYER | TALL_LAYER)
        self.max_speed_seen = 0.0
        """The highest linear speed (m/s) any box has had when looked at: an explosion watch."""
        self.recording: list[Frame] | None = None
        """The frames of the recording in progress (``start_recording``), None when not recording."""
        self._frame_every = 1
        self._recorded_step = 0
        self._log: list[tuple] | None = None
        """The operations on the space since ``start_log`` (None when not logging): what ``replay`` repeats."""

    # --- building ------------------------------------------------------------------
    def add_box(self, box: Box) -> SimObject:
        """Put a box on the table (the first one added is the target)."""
        cfg = self.config
        mass = cfg.object_mass
        size = (2 * box.half_length * MM, 2 * box.half_width * MM)
        body = pymunk.Body(mass, pymunk.moment_for_box(mass, size))
        body.position = (box.x * MM, box.y * MM)
        body.angle = box.yaw
        shape = pymunk.Poly.create_box(body, size)
        shape.friction = cfg.shape_friction
        shape.elasticity = 0.0
        normal_force = mass * cfg.gravity * MM                  # m g, in kg mm / s^2
        slide = pymunk.PivotJoint(self.space.static_body, body, (0, 0), (0, 0))
        slide.max_bias = 0.0                                    # brake only, never pull back
        slide.max_force = cfg.table_friction * normal_force
        spin = pymunk.GearJoint(self.space.static_body, body, 0.0, 1.0)
        spin.max_bias = 0.0
        r_eff = effective_friction_radius(box.half_length, box.half_width) * MM
        spin.max_force = cfg.table_friction * normal_force * r_eff
        self.space.add(body, shape, slide, spin)
        obj = SimObject(body, shape, (slide, spin), box.half_length, box.half_width, box.half_height)
        self.objects.append(obj)
        self._set_filter(obj, len(self.objects) - 1)
        return obj

    def _set_filter(self, obj: SimObject, index: int):
        if index == 0:
            category = TARGET_LAYER
        elif 2 * obj.half_height > self.push_height:
            category = TALL_LAYER
        else:
            category = SHORT_LAYER
        mask = ALL_OBJECTS | (FINGER_LAYER if category != SHORT_LAYER else 0)
        obj.shape.filter = pymunk.ShapeFilter(categories=category, mask=mask)

    def set_push_height(self, height: float):
        """The finger's height (m) above the table: it will hit the target and boxes taller than this."""
        self.push_height = float(height)
        for index, obj in enumerate(self.objects):
            self._set_filter(obj, index)

    def remove(self, index: int):
        """Take object ``index`` off the table (it fell, or the scene's clean-up removed it)."""
        obj = self.objects[index]
        if obj.on_table:
            self.space.remove(obj.body, obj.shape, *obj.joints)
            obj.on_table = False
            if self._log is not None:
                self._log.append(("remove", index))

    # --- state -----------------------------------------------------------------------
    def boxes(self) -> list[Box]:
        """Every object still on the table, target first (the target is always included)."""
        return [o.box() for i, o in enumerate(self.objects) if i == 0 or o.on_table]

    def obstacle_indices(self) -> list[int]:
        """Indices in ``objects`` of the obstacles still on the table."""
        return [i for i, o in enumerate(self.objects) if i > 0 and o.on_table]

    def _off_table(self, obj: SimObject) -> bool:
        x, y = obj.body.position
        half = self.config.half_workspace * MM
        return abs(x) > half or abs(y) > half

    def remove_fallen(self) -> list[int]:
        """Remove obstacles whose centre has left the table (they fall off); returns their indices.

        The target is never removed here: the episode's end test looks at it.
        """
        fallen = [i for i in self.obstacle_indices() if self._off_table(self.objects[i])]
        for i in fallen:
            self.remove(i)
        return fallen

    def check(self) -> bool:
        """One look at the bodies: remove fallen obstacles, record the peak speed, and say whether all are still.

        Still means every body slower than settle_speed and turning slower than settle_angular_speed.
        """
        cfg = self.config
        still_linear, still_angular = cfg.settle_speed * MM, cfg.settle_angular_speed
        half = cfg.half_workspace * MM
        settled, peak = True, 0.0
        get_position, get_velocity = chipmunk.cpBodyGetPosition, chipmunk.cpBodyGetVelocity
        # The hottest loop of a push (every settle_check_every physics steps): _off_table inlined, the C getters.
        for i, obj in enumerate(self.objects):
            if not obj.on_table:
                continue
            handle = obj.body._body
            if i > 0:
                position = get_position(handle)
                if abs(position.x) > half or abs(position.y) > half:
                    self.remove(i)
                    continue
            velocity = get_velocity(handle)
            speed = math.hypot(velocity.x, velocity.y)
            if speed > peak:
                peak = speed
            if settled:
                settled = speed <= still_linear and abs(chipmunk.cpBodyGetAngularVelocity(handle)) <= still_angular
        self.max_speed_seen = max(self.max_speed_seen, peak / MM)
        return settled

    def target_fell(self) -> bool:
        """True when the target's centre is off the table."""
        return self._off_table(self.objects[0])

    def frame(self, time: float | None = None) -> Frame:
        """The current poses of the boxes and of the finger as a Frame (time defaults to ``self.time``)."""
        finger = None
        if self.finger_body.space is not None:
            x, y = self.finger_body.position
            finger = (x / MM, y / MM, self.finger_body.angle)
        return Frame(self.time if time is None else time, tuple(self.boxes()), finger)

    # --- recording -------------------------------------------------------------------------
    # --- time ------------------------------------------------------------------------------
    def step(self, n: int = 1):
        """Advance the physics by n steps of time_step (recording a frame on the interval when recording)."""
        dt, space_step, space = self.config.time_step, chipmunk.cpSpaceStep, self.space._space
        if self._log is not None:
            self._log.append(("step", n))
        if self.recording is None:
            for _ in range(n):
                space_step(space, dt)
        else:
            start, every = self.steps, self._frame_every
            for k in range(1, n + 1):
                space_step(space, dt)
                if (start + k) % every == 0:
                    self.recording.append(self.frame(self.time + k * dt))
                    self._recorded_step = start + k
        self.time += n * dt
        self.steps += n

    def deepest_overlap(self) -> float:
        """The largest overlap depth (m, SAT) between two footprints on the table; -inf with fewer than two boxes."""
        rects = rectangles_of([o.box() for o in self.objects if o.on_table])
        depth = penetration_depths(rects, rects)
        np.fill_diagonal(depth, -np.inf)
        return float(depth.max(initial=-np.inf))

    def settle(self, timeout: float | None = None) -> bool:
        """Step until everything is still and nothing overlaps, or ``timeout`` seconds (default settle_timeout) passed.

        Still: every body slower than settle_speed and settle_angular_speed.
        pymunk separates overlapping boxes by a position correction that leaves
        their velocities at zero, so a scene can look still while two boxes
        still overlap by more than a millimetre; the settle then goes on until
        no two footprints overlap by more than settle_overlap. The overlap is
        only measured once the scene is still, so a scene without such an
        overlap takes exactly the steps it took before this rule existed.
        Obstacles that leave the table on the way are removed. Returns True if
        the scene settled (still and without overlap) in time.
        """
        cfg = self.config
        timeout = cfg.settle_timeout if timeout is None else timeout
        max_steps = math.ceil(timeout / cfg.time_step)
        done = 0
        while True:
            if self.check() and self.deepest_overlap() <= cfg.settle_overlap:
                return True
            if done >= max_steps:
                return False
            self.step(cfg.settle_check_every)
            done += cfg.settle_check_every

    def hug(self, force: float, duration: float):
        """Pull every obstacle toward the target's centre with ``force`` newtons for ``duration`` seconds.

        The pull points at where the target's centre is when the hug starts (as
        in the released code). It is made by springs, one per obstacle, anchored
        at that point: a spring of stiffness k = F / L whose rest length is -L
        pulls with k (L + distance), which is F to within distance / L (0.02 %
        for L = 1 km); pymunk then applies it without a Python loop per step.
        """
        cfg = self.config
        springs = self._hug_springs(force)
        try:
            steps = round(duration / cfg.time_step)
            for done in range(0, steps, cfg.settle_check_every):
                self.step(min(cfg.settle_check_every, steps - done))
                self.check()
        finally:
            self._unhug(springs)
        self.remove_fallen()

    def _hug_springs(self, force: float) -> list:
        """Add the hug's springs (``hug``) on the obstacles now on the table; returns them."""
        long = 1000.0 * MM
        anchor = tuple(self.objects[0].body.position)
        springs = [pymunk.DampedSpring(self.space.static_body, self.objects[i].body, anchor, (0, 0),
                                       rest_length=-long, stiffness=force * MM / long, damping=0.0)
                   for i in self.obstacle_indices()]
        self.space.add(*springs)
        if self._log is not None:
            self._log.append(("hug", force))
        return springs

    def _unhug(self, springs: list) -> None:
        self.space.remove(*springs)
        if self._log is not None:
            self._log.append(("unhug", None))

    # --- logging and replaying what was done to the space -----------------------------
    def start_log(self) -> None:
        """Log from now on every operation that changes the space (physics steps, removals, the hug's springs);
        for building a scene (``singlib.scene.record_random_scene``): a push is refused while logging."""
        self._log = []

    def stop_log(self) -> tuple:
        """Stop logging; returns the log: ``("step", n)``, ``("remove", index)``, ``("hug", force)``,
        ``("unhug", None)`` in the order they were done."""
        if self._log is None:
            raise RuntimeError("stop_log() without start_log()")
        log, self._log = tuple(self._log), None
        return log

    def replay(self, log: tuple) -> None:
        """Do to this simulator what ``log`` records (``stop_log``) and nothing else: no checks, no reads.

        Chipmunk is deterministic: the same boxes built into a new space and the same operations in the same
        order give the same bodies, bit for bit, as the run that was logged, so replaying a settled scene's log
        skips every test that decided those operations (the settle tests, the overlap and fall checks). The steps
        go through ``step`` in the logged chunks, so the simulated time and the step counter come out as the
        logged run's; the peak speed, which only those tests record, is left to the caller (``replay_scene``).
        """
        springs = []
        for operation, value in log:
            if operation == "step":
                self.step(value)
            elif operation == "remove":
                self.remove(value)
            elif operation == "hug":
                springs = self._hug_springs(value)
            elif operation == "unhug":
                self._unhug(springs)
            else:
                raise ValueError(f"unknown operation {operation!r} in a simulator log")

    def push(self, p1, p2) -> int:
        """Drive the finger from p1 to p2 (metres) with a quintic time law at push_speed mean speed.

        The finger is a kinematic square aligned with the push; it is on the
        table only during the stroke. Returns the number of physics steps taken.
        """
        cfg = self.config
        if self._log is not None:
            raise RuntimeError("push() while logging: a simulator log records a scene's building, not pushes")
        p1 = np.asarray(p1, dtype=float) * MM
        p2 = np.asarray(p2, dtype=float) * MM
        stroke = p2 - p1
        length = float(np.hypot(*stroke))
        n = max(1, math.ceil(length / (cfg.push_speed * MM) / cfg.time_step))
        body = self.finger_body
        body.position = tuple(p1)
        body.angle = math.atan2(stroke[1], stroke[0]) if length > 0 else 0.0
        body.angular_velocity = 0.0
        self.space.add(body, self.finger)
        (x1, y1), (dx, dy), dt = p1, stroke, cfg.time_step
        every, recording = cfg.settle_check_every, self.recording is not None
        space, finger = self.space._space, body._body
        space_step, get_position = chipmunk.cpSpaceStep, chipmunk.cpBodyGetPosition
        set_velocity = chipmunk.cpBodySetVelocity
        # Where the finger is to be after each step k (mm): p1 + s((k + 1) / n) (p2 - p1), all n points at once.
        s = quintic(np.arange(1, n + 1) / n)
        path = zip((x1 + s * dx).tolist(), (y1 + s * dy).tolist(), strict=True)
        try:
            for k, (x, y) in enumerate(path):
                position = get_position(finger)
                # A kinematic body moves by its velocity: aim to be exactly on the path after this step.
                set_velocity(finger, ((x - position.x) / dt, (y - position.y) / dt))
                if recording:
                    self.step()
                else:                                   # self.step() without its per-call overhead
                    space_step(space, dt)
                    self.time += dt
                    self.steps += 1
                if k % every == 0:
                    self.check()
        finally:
            body.velocity = (0.0, 0.0)
            self.space.remove(body, self.finger)
        return n
