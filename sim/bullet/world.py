"""The physics world: a PyBullet client with the floor and the map's walls (docs/bullet.md).

Every PyBullet call passes ``physicsClientId``: several worlds may live in one process. The
physics runs at the fixed step of its profile (:mod:`sim.bullet.physics`: 1/60 s for ``fast``,
the default, 1/240 s for ``accurate``); one call to :meth:`BulletWorld.step` advances one control
period of ``substeps`` physics steps inside the engine (its own sub-stepping), so Python is
called once per control period, not once per physics step.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from sim.bullet.physics import CONTROL_PERIOD, PhysicsProfile, with_time_step
from sim.maps import GridMap

#: Default cell size (m): the chair's turning circle (1.00 m) plus 12.5 cm on each side.
DEFAULT_CELL_SIZE = 1.25
WALL_HEIGHT = 2.0
#: Set-back of a wall face from the cell edge where it faces a free cell (in cells: 2.5 cm)
WALL_INSET = 0.02
GRAVITY = 9.81
#: PyBullet's limit on the shapes of one compound collision shape.
MAX_COMPOUND_SHAPES = 16

WALL_RGBA = [0.55, 0.52, 0.48, 1.0]
FLOOR_RGBA = [0.86, 0.82, 0.72, 1.0]


def wall_boxes(walls: np.ndarray) -> list[tuple[float, float, float, float]]:
    """The wall cells as boxes ``(x0, y0, x1, y1)`` in cell units: each cell's box is set back by
    :data:`WALL_INSET` on every side that faces a free cell, and flush with a neighbouring wall
    cell. So walls that meet only at a corner leave a narrow gap there, and the scanner can see a
    free diagonal cell between them (docs/bullet.md), while every wall cell's interior is solid.
    Along each row, neighbouring wall cells with the same north and south set-backs share one box
    (fewer boxes, a cheaper broad phase)."""
    height, width = walls.shape

    def wall(x: int, y: int) -> bool:
        return not (0 <= x < width and 0 <= y < height) or bool(walls[y, x])

    boxes = []
    for y in range(height):
        x = 0
        while x < width:
            if not walls[y, x]:
                x += 1
                continue
            north, south = not wall(x, y + 1), not wall(x, y - 1)
            x0 = x
            while x + 1 < width and walls[y, x + 1] and (not wall(x + 1, y + 1), not wall(x + 1, y - 1)) == (north, south):
                x += 1
            boxes.append((
                x0 + (WALL_INSET if not wall(x0 - 1, y) else 0.0),
                y + (WALL_INSET if south else 0.0),
                x + 1 - (WALL_INSET if not wall(x + 1, y) else 0.0),
                y + 1 - (WALL_INSET if north else 0.0),
            ))
            x += 1
    return boxes


class BulletWorld:
    """A PyBullet client holding the floor and the walls of ``grid_map``, ``cell_size`` metres per
    cell; the centre of cell ``(x, y)`` is ``((x + 0.5) * cell_size, (y + 0.5) * cell_size)``.
    ``physics`` is a profile of :mod:`sim.bullet.physics` (a name, a profile, or None for the
    default); ``time_step``, when given, replaces the profile's physics step. ``substeps`` physics
    steps make one control period (default: the nearest to 1/60 s)."""

    def __init__(
        self,
        grid_map: GridMap,
        cell_size: float = DEFAULT_CELL_SIZE,
        time_step: float | None = None,
        substeps: int | None = None,
        gui: bool = False,
        physics: str | PhysicsProfile | None = None,
    ):
        if cell_size < 1.0:
            raise ValueError(f"cell_size must be at least 1.0 m (the chair turns in a cell), got {cell_size}")
        self.physics = with_time_step(physics, time_step)
        time_step = self.physics.time_step
        if substeps is None:
            substeps = max(1, round(CONTROL_PERIOD / time_step))
        if substeps < 1:
            raise ValueError(f"substeps must be a positive number, got {substeps}")
        self.map = grid_map
        self.cell_size = float(cell_size)
        self.time_step = float(time_step)
        self.substeps = int(substeps)
        self.control_period = self.time_step * self.substeps
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        self._connected = True
        cid = self.client
        pb.resetSimulation(physicsClientId=cid)
        pb.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=cid)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=self.control_period,
            numSubSteps=self.substeps,
            numSolverIterations=self.physics.solver_iterations,
            enableConeFriction=int(self.physics.cone_friction),
            deterministicOverlappingPairs=1,
            physicsClientId=cid,
        )
        if gui:
            pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=cid)
        self.floor = self._build_floor()
        self.walls = self._build_walls()
        self.physics_steps = 0

    # ------------------------------------------------------------------ building
    def _build_floor(self) -> int:
        cid = self.client
        w, h = self.map.width * self.cell_size, self.map.height * self.cell_size
        collision = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=cid)
        # the plane has no picture in the software renderer: a thin box stands in for it
        visual = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[w / 2, h / 2, 0.005],
                                      visualFramePosition=[w / 2, h / 2, -0.005],
                                      rgbaColor=FLOOR_RGBA, physicsClientId=cid)
        return pb.createMultiBody(0.0, collision, visual, physicsClientId=cid)

    def _build_walls(self) -> int:
        """All wall cells as ONE static body of boxes. PyBullet holds at most 16 shapes per
        compound, so the boxes come in groups of 16: the base's, then fixed massless links'."""
        cid, cs = self.client, self.cell_size
        rects = wall_boxes(self.map.walls)
        half, centre = [], []
        for x0, y0, x1, y1 in rects:
            half.append([(x1 - x0) * cs / 2, (y1 - y0) * cs / 2, WALL_HEIGHT / 2])
            centre.append([(x0 + x1) * cs / 2, (y0 + y1) * cs / 2, WALL_HEIGHT / 2])
        shapes = []
        for i in range(0, len(rects), MAX_COMPOUND_SHAPES):
            h, c = half[i:i + MAX_COMPOUND_SHAPES], centre[i:i + MAX_COMPOUND_SHAPES]
            n = len(h)
            collision = pb.createCollisionShapeArray(
                [pb.GEOM_BOX] * n, halfExtents=h, collisionFramePositions=c, physicsClientId=cid
            )
            # colours are set afterwards: rgbaColors in createVisualShapeArray crashes PyBullet 3.2.7
            visual = pb.createVisualShapeArray(
                [pb.GEOM_BOX] * n, halfExtents=h, visualFramePositions=c, physicsClientId=cid
            )
            shapes.append((collision, visual))
        links = shapes[1:]
        m = len(links)
        body = pb.createMultiBody(
            0.0, shapes[0][0], shapes[0][1],
            linkMasses=[0.0] * m,
            linkCollisionShapeIndices=[c for c, _ in links],
            linkVisualShapeIndices=[v for _, v in links],
            linkPositions=[[0.0, 0.0, 0.0]] * m,
            linkOrientations=[[0.0, 0.0, 0.0, 1.0]] * m,
            linkInertialFramePositions=[[0.0, 0.0, 0.0]] * m,
            linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * m,
            linkParentIndices=[0] * m,
            linkJointTypes=[pb.JOINT_FIXED] * m,
            linkJointAxis=[[0.0, 0.0, 1.0]] * m,
            # static rigid bodies inside: as a Featherstone multibody the walls' links cost 40%
            # of every physics step; in maximal coordinates they cost nothing
            useMaximalCoordinates=True,
            physicsClientId=cid,
        )
        for link in range(-1, m):
            pb.changeVisualShape(body, link, rgbaColor=WALL_RGBA, physicsClientId=cid)
        self.n_wall_boxes = len(rects)
        return body

    # ------------------------------------------------------------------ geometry
    def cell_centre(self, x: int, y: int) -> tuple[float, float]:
        return ((x + 0.5) * self.cell_size, (y + 0.5) * self.cell_size)

    def cell_of(self, x_m: float, y_m: float) -> tuple[int, int]:
        return int(np.floor(x_m / self.cell_size)), int(np.floor(y_m / self.cell_size))

    # ------------------------------------------------------------------ running
    def step(self) -> None:
        """One control period (``substeps`` physics steps inside the engine)."""
        pb.stepSimulation(physicsClientId=self.client)
        self.physics_steps += self.substeps

    @property
    def connected(self) -> bool:
        return self._connected

    def close(self) -> None:
        """Disconnect; safe to call twice."""
        if self._connected:
            self._connected = False
            try:
                pb.disconnect(physicsClientId=self.client)
            except pb.error:
                pass

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
