"""The 3D twin in viser: handles created once, assigned per frame.

Shared by every browser (``server.scene``). Per frame only the moving parts are assigned: the
turntable's rotation, the boom's batched box instances, the lift cylinder, the basket, the laser
dot and (at a lower rate) the tip paths. The static geometry comes from
:mod:`awp_console.console.geometry`; the per-frame poses, and which parts moved, from one compiled
call (:mod:`.scene_kernel`: 3 us a frame, where the same in Python floats took 300 us of the
display thread).

A value is sent only when it moved by more than the screen shows (``POSITION_TOL_M``,
``ANGLE_TOL_RAD``) from what was last sent, so the browser is never further off than that and a
still machine costs no scene messages (issue 15).
"""

from __future__ import annotations

import math

import numpy as np

from awp_console.console import geometry as geo
from awp_console.console import scene_frame as sf
from awp_console.console import scene_kernel
from awp_console.console import viser_setters as send

UNIT_BOX_V = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)], dtype=np.float32)
UNIT_BOX_F = np.array(
    [
        [0, 1, 3],
        [0, 3, 2],
        [4, 6, 7],
        [4, 7, 5],
        [0, 4, 5],
        [0, 5, 1],
        [2, 3, 7],
        [2, 7, 6],
        [0, 2, 6],
        [0, 6, 4],
        [1, 5, 7],
        [1, 7, 3],
    ],
    dtype=np.uint32,
)
PATH_POINTS = 300
#: a part moved less than this since it was last sent is not sent again: a seventh of a pixel
#: at the closest preset view (home: 24 m away, viser's 75 deg field of view on 1000 px, 37 mm a
#: pixel). Above the sensors' dither at rest: the quantised L_AB and telescope readings move the
#: shown basket by 1-5 mm from tick to tick, and with 0.1 mm a still machine sent 8-10 scene
#: messages every frame (2 of the console's 15.7 % CPU at 30 Hz). Scales of unit boxes are
#: lengths, so they use it too
POSITION_TOL_M = 5e-3
#: the same for orientations, the rotation between the shown and the new orientation (theta2's
#: dither at rest spans 5e-4 rad): 20 mm at a 20 m boom's end, half a pixel at the home view
ANGLE_TOL_RAD = 1e-3


class TwinScene:
    def __init__(self, scene, machine, building=None):
        self.scene, self.m = scene, machine
        g = machine.geometry
        self.L01 = g.L_O0O1_m
        self.base = g.base_height_m
        self.lengths = tuple(s.length_m for s in machine.plant.boom.sections)  # drawn shape only
        self.l3_min = g.l3_retracted_m
        lm = g.lift_mount
        self.mount = (lm.L_AO1_m, lm.L_BO1_m, math.radians(lm.angle_O0O1A_deg), math.radians(lm.angle_BO1O3_deg))
        self.building = building
        self.exaggeration = 1.0
        self.shape = sf.BoomShape(
            self.L01, self.lengths, self.l3_min, self.mount, machine.hardware.lift_cylinder.closed_length_m
        )
        self._rated_kg = machine.rated_payload_kg
        #: the frame's moving parts and what the browsers hold of them
        self._frame = scene_kernel.SentFrame(self.shape, POSITION_TOL_M, ANGLE_TOL_RAD)
        self._build_static()
        #: each part's handle and attribute (``node.attribute`` of :func:`scene_kernel.parts`)
        self._targets = tuple(
            (getattr(self, node), attr) for node, attr in (part.key.split(".") for part in self._frame.parts)
        )

    # -- once ---------------------------------------------------------------------------
    def _build_static(self) -> None:
        s, g, z0 = self.scene, self.m.geometry, -self.m.geometry.base_height_m
        s.set_up_direction("+z")
        # without a key light the default environment washes the model out (seen in screenshots)
        s.add_light_directional("/light/sun", intensity=2.0, wxyz=(0.9, 0.3, -0.3, 0.0), cast_shadow=False)
        # viser's default lights cast shadows: cascaded shadow maps draw the scene again for each
        # cascade every frame, which a software renderer pays for on the page's main thread
        s.configure_default_lights(enabled=True, cast_shadow=False)
        # no shadow plane: its full-screen shader made software-rendered browsers drop drag events
        s.add_grid(
            "/ground",
            width=60.0,
            height=60.0,
            cell_size=2.0,
            section_size=10.0,
            position=(4.0, 0.0, z0),
            plane="xy",
            shadow_opacity=0.0,
        )
        ch = g.chassis
        wheel_r = 0.55
        body_h = 0.7
        body_z = z0 + wheel_r + 0.45
        s.add_box(
            "/chassis/body",
            dimensions=(ch.length_m, ch.width_m, body_h),
            color=(200, 200, 200),
            position=(-0.4, 0.0, body_z),
        )
        front_x, rear_x = -0.4 + ch.length_m * 0.32, -0.4 - ch.length_m * 0.32
        for side in (-1, 1):
            s.add_cylinder(
                f"/chassis/front_wheel_{side}",
                radius=wheel_r,
                height=0.45,
                color=(30, 30, 30),
                position=(front_x, side * (ch.width_m / 2 - 0.1), z0 + wheel_r),
                wxyz=(0.7071, 0.7071, 0, 0),
            )
        self.axle = s.add_box(
            "/chassis/rear_axle",
            dimensions=(0.25, ch.rear_track_m.min, 0.25),
            color=(80, 80, 80),
            position=(rear_x, 0.0, z0 + wheel_r),
        )
        self.rear_wheels = [
            s.add_cylinder(
                f"/chassis/rear_wheel_{side}",
                radius=wheel_r,
                height=0.45,
                color=(30, 30, 30),
                wxyz=(0.7071, 0.7071, 0, 0),
                position=(rear_x, side * ch.rear_track_m.min / 2, z0 + wheel_r),
            )
            for side in (-1, 1)
        ]
        self._rear_x, self._wheel_z = rear_x, z0 + wheel_r
        self.set_track(ch.rear_track_m.min)
        # turntable frame rotates with theta1; children in its own coordinates
        self.turntable = s.add_frame("/turntable", show_axes=False)
        tt_z = body_z + body_h / 2
        s.add_cylinder(
            "/turntable/disc",
            radius=ch.turntable_radius_m,
            height=0.35,
            color=(240, 200, 40),
            position=(0.0, 0.0, tt_z + 0.175),
        )
        s.add_box(
            "/turntable/tower",
            dimensions=(1.2, 0.9, -tt_z - 0.35),
            color=(240, 200, 40),
            position=(self.L01 * 0.5, 0.0, (tt_z + 0.35) / 2),
        )
        s.add_box(
            "/turntable/counterweight", dimensions=(1.0, 2.0, 0.9), color=(90, 90, 90), position=(-1.4, 0.0, tt_z + 0.8)
        )
        lim = self.m.limits
        env = geo.envelope_outline(
            self.L01,
            (math.radians(lim.joints.theta2_deg.min), math.radians(lim.joints.theta2_deg.max)),
            (lim.joints.l3_m.min, lim.joints.l3_m.max),
            lim.cartesian.z_min_m,
            lim.cartesian.reach_max_m,
        )
        s.add_line_segments(
            "/turntable/envelope",
            points=np.stack([env[:-1], env[1:]], axis=1),
            colors=(120, 170, 255),
            thickness=1.5,
            thickness_units="screen",
        )
        pose = geo.boom_pose(self.L01, 0.0, -math.pi / 2, self.l3_min)
        p, q, sc, col = geo.boom_instances(pose, self.lengths, self.l3_min, np.zeros(3))
        self.boom = s.add_batched_meshes_simple(
            "/boom",
            vertices=UNIT_BOX_V,
            faces=UNIT_BOX_F,
            batched_wxyzs=q,
            batched_positions=p,
            batched_scales=sc,
            batched_colors=col,
            lod="off",
            flat_shading=True,
        )
        # the lift cylinder's frame sits at pin A pointing at pin B: the barrel is still in it
        self.lift = s.add_frame("/lift", show_axes=False)
        self.barrel = s.add_box("/lift/barrel", dimensions=(1.0, 0.2, 0.2), color=(60, 60, 60))
        self.rod = s.add_box("/lift/rod", dimensions=(1.0, 0.11, 0.11), color=(210, 210, 220))
        self.basket = s.add_frame("/basket", show_axes=False)
        s.add_box("/basket/floor", dimensions=(0.9, 1.8, 0.1), color=(240, 200, 40), position=(0.55, 0, -1.0))
        for i, (px, py, dx, dy) in enumerate(
            ((0.55, 0.9, 0.9, 0.05), (0.55, -0.9, 0.9, 0.05), (1.0, 0.0, 0.05, 1.8), (0.1, 0.0, 0.05, 1.8))
        ):
            s.add_box(f"/basket/rail{i}", dimensions=(dx, dy, 0.06), color=(240, 200, 40), position=(px, py, 0.05))
            s.add_box(
                f"/basket/post{i}",
                dimensions=(0.05, 0.05, 1.05),
                color=(240, 200, 40),
                position=(px + (dx / 2 - 0.03 if dx > 0.1 else 0), py + (dy / 2 - 0.03 if dy > 0.1 else 0), -0.48),
            )
        self.payload = s.add_box(
            "/basket/payload", dimensions=(0.4, 0.4, 0.5), color=(160, 82, 45), position=(0.55, 0.3, -0.7)
        )
        # moving parts are boxes/points assigned by pose, not line geometry rebuilt each frame
        # (rebuilding fat lines per frame starved software-rendered browsers of input events)
        self.laser_beam = s.add_box("/laser/beam", dimensions=(1.0, 0.03, 0.03), color=(255, 0, 0), visible=False)
        self.laser_dot = s.add_icosphere("/laser/dot", radius=0.15, color=(255, 0, 0), visible=False)
        self.path_d = s.add_point_cloud("/paths/desired", points=np.zeros((1, 3)), colors=(0, 200, 0), point_size=0.08)
        self.path_a = s.add_point_cloud("/paths/actual", points=np.zeros((1, 3)), colors=(230, 90, 20), point_size=0.08)
        if self.building is not None:
            self._build_building()

    def _build_building(self) -> None:
        b, s, z0 = self.building, self.scene, -self.base
        s.add_box(
            "/building/box",
            dimensions=(b.x_max - b.x_min, b.y_max - b.y_min, b.height_m),
            color=(190, 170, 150),
            opacity=0.85,
            position=((b.x_min + b.x_max) / 2, (b.y_min + b.y_max) / 2, z0 + b.height_m / 2),
        )
        pts = b.edge_path - np.array([0.02, 0, 0])
        s.add_line_segments(
            "/building/edge",
            points=np.stack([pts[:-1], pts[1:]], axis=1),
            colors=(20, 20, 20),
            thickness=4.0,
            thickness_units="screen",
        )
        s.add_icosphere("/building/start", radius=0.25, color=(0, 200, 0), position=tuple(pts[0]))
        s.add_icosphere("/building/end", radius=0.25, color=(220, 0, 0), position=tuple(pts[-1]))

    # -- settings -------------------------------------------------------------------------
    def set_track(self, track_m: float) -> None:
        rng = self.m.geometry.chassis.rear_track_m
        track = rng.clamp(track_m)
        self.axle.dimensions = (0.25, track, 0.25)
        for side, w in zip((-1, 1), self.rear_wheels):
            w.position = (self._rear_x, side * track / 2, self._wheel_z)

    # -- per frame ------------------------------------------------------------------------
    def update(self, joints, tip_deflection: np.ndarray, payload_kg: float, laser: tuple | None) -> None:
        """Assign the moving parts that moved (:mod:`.scene_kernel`). ``joints`` is a Joints;
        deflection in O0, m (not exaggerated); ``laser``: (origin, hit) in O0, m, or None."""
        k = self.exaggeration
        dx, dy, dz = (float(v) * k for v in tip_deflection)
        fr = self._frame
        share = payload_kg / self._rated_kg
        moved = (
            fr.moved()
            if fr.step(joints.theta1, joints.theta2, joints.l3, joints.theta5, dx, dy, dz, share, laser)
            else ()
        )
        for p in moved:
            if p == fr.laser_first:
                break
            self._send_part(p, fr.value(p))
        self.payload.visible = payload_kg > 0
        for p in moved:
            if p >= fr.laser_first:
                self._send_part(p, fr.value(p))
        self.laser_dot.visible = self.laser_beam.visible = laser is not None

    def _send_part(self, p: int, value: np.ndarray) -> None:
        """Send part ``p`` of the frame (:func:`scene_kernel.parts`) and record what the browsers
        hold of it now. viser's pose setters (:mod:`.viser_setters`) skip a value within its
        ``np.allclose`` of the one held, so what a pose handle holds is recorded."""
        handle, attr = self._targets[p]
        if attr == "position":
            send.set_position(handle, tuple(value.tolist()))
            self._frame.record(p, handle.position)
        elif attr == "wxyz":
            send.set_wxyz(handle, tuple(value.tolist()))
            self._frame.record(p, handle.wxyz)
        elif attr == "scale":
            send.set_prop(handle, "scale", tuple(value.tolist()))
            self._frame.record(p, value)
        else:  # the boom's batched positions, orientations, scales
            width = 4 if attr == "wxyzs" else 3
            send.set_array(handle, "batched_" + attr, value.astype(np.float32).reshape(-1, width))
            self._frame.record(p, value)

    def sent(self) -> dict[str, tuple[float, ...]]:
        """What the browsers were last sent of each moving part (``node.attribute``)."""
        return self._frame.sent()

    def update_paths(self, desired: np.ndarray, actual: np.ndarray) -> None:
        for h, pts in ((self.path_d, desired), (self.path_a, actual)):
            pts = pts[~np.isnan(pts).any(axis=1)][-PATH_POINTS:]
            if len(pts) >= 2:
                h.points = pts.astype(np.float32)
