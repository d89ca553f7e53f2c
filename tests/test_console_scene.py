"""The 3D twin's per-frame update (issue 15): the float geometry matches the numpy reference,
the browser's copy of every moving part stays within the send thresholds of the exact pose, and
a machine that does not move (beyond the thresholds) sends the browsers nothing."""

from __future__ import annotations

import math
import struct
import time

import numpy as np
import pytest

from awp_console.config import load_machine
from awp_console.console import geometry as geo
from awp_console.console import scene_frame as sf
from awp_console.console.scene import ANGLE_TOL_RAD, POSITION_TOL_M, TwinScene
from awp_console.control.kinematics import Joints
from awp_console.training.scenarios import load_building

F32 = float(np.finfo(np.float32).eps)  # the batched arrays go out as float32
#: viser's pose setters skip a value within np.allclose (rtol 1e-5) of the one they hold
VISER_RTOL = 1e-5


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


def _ignore(*args) -> None:
    pass


@pytest.fixture(scope="module")
def twin(machine):
    import viser

    from awp_console.console.access import OriginPolicy
    from awp_console.console.web import Site

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    # the console's web gate, as a console sets it up (once any console ran in this process, the
    # gate refuses a port that has no site: fail closed)
    site = Site(server, OriginPolicy.for_console("127.0.0.1", server.get_port()), dict, _ignore, _ignore)
    try:
        yield server, TwinScene(server.scene, machine, load_building())
    finally:
        site.close()
        server.stop()


def _shape(machine) -> sf.BoomShape:
    g, lm = machine.geometry, machine.geometry.lift_mount
    return sf.BoomShape(
        g.L_O0O1_m,
        tuple(s.length_m for s in machine.plant.boom.sections),
        g.l3_retracted_m,
        (lm.L_AO1_m, lm.L_BO1_m, math.radians(lm.angle_O0O1A_deg), math.radians(lm.angle_BO1O3_deg)),
        machine.hardware.lift_cylinder.closed_length_m,
    )


def _rotate(q, v) -> np.ndarray:
    w, x, y, z = q
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    return r @ np.asarray(v, dtype=float)


def _angle(q, p) -> float:
    """Rotation angle between unit quaternions (rad), well conditioned for small angles."""
    q, p = np.asarray(q, dtype=float), np.asarray(p, dtype=float)
    chord = float(min(np.linalg.norm(q - p), np.linalg.norm(q + p)))
    return 4 * math.asin(min(1.0, chord / 2))


def _quat_angles(qs, ps) -> float:
    return max(_angle(q, p) for q, p in zip(qs, ps))


def _parts(frame, t1, t2, l3, t5, d, share=0.5, laser=None) -> dict[str, np.ndarray]:
    """The scene kernel's parts for these joints, deflection, payload share and laser, by key."""
    frame.step(t1, t2, l3, t5, *(float(v) for v in d), share, laser)
    return {part.key: frame.value(p).copy() for p, part in enumerate(frame.parts)}


def _wxyz_z(angle: float) -> tuple[float, float, float, float]:
    return (math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2))


def test_the_frames_parts_match_the_numpy_geometry(machine):
    """The compiled frame (scene_kernel) against geometry.py's numpy reference: the boom's bent
    segments, the basket, the lift cylinder's frame, barrel and rod, the turntable, the payload
    box and the laser's beam."""
    from awp_console.console.scene_kernel import SentFrame, kernels, scene_step

    assert kernels()["scene_step"] is not scene_step  # compiled (numba is a dependency)
    shape = _shape(machine)
    frame = SentFrame(shape, POSITION_TOL_M, ANGLE_TOL_RAD)
    rng = np.random.default_rng(3)
    for _ in range(50):
        t1, t2 = rng.uniform(-math.pi, math.pi), rng.uniform(-1.4, 0.2)
        l3, t5 = rng.uniform(shape.l3_min_m, machine.limits.joints.l3_m.max), rng.uniform(-1, 1)
        d = rng.normal(0, 0.2, 3)
        share = rng.uniform(0, 3)
        origin, hit = rng.normal(0, 5, 3), rng.normal(0, 5, 3)
        f = _parts(frame, t1, t2, l3, t5, d, share, (origin, hit))
        pose = geo.boom_pose(shape.L01_m, t1, t2, l3)
        p, q, sc, _ = geo.boom_instances(pose, shape.lengths_m, shape.l3_min_m, d)
        assert np.allclose(f["boom.positions"].reshape(-1, 3), p, atol=1e-9)
        assert np.allclose(f["boom.wxyzs"].reshape(-1, 4), q, atol=1e-9)
        assert np.allclose(f["boom.scales"].reshape(-1, 3), sc, atol=1e-9)
        assert np.allclose(f["basket.position"], pose.tip + d, atol=1e-9)
        assert _angle(f["basket.wxyz"], _wxyz_z(t1 + t5)) < 1e-9  # level, turned by theta1 + theta5
        assert _angle(f["turntable.wxyz"], _wxyz_z(t1)) < 1e-9
        assert np.allclose(sf.bending_only(tuple(d), t1, t2), d - (d @ pose.axis) * pose.axis, atol=1e-12)
        a, b = geo.lift_pins(shape.L01_m, t1, t2, *shape.mount)
        lab = float(np.linalg.norm(b - a))
        assert np.allclose(f["lift.position"], a, atol=1e-9)
        x = _rotate(f["lift.wxyz"], (1, 0, 0))
        assert np.allclose(x, (b - a) / lab, atol=1e-9)  # the frame points A -> B
        if abs(x[2]) < 0.9:  # its y stays horizontal (unless the cylinder stands near vertical)
            assert abs(_rotate(f["lift.wxyz"], (0, 1, 0))[2]) < 1e-9
        barrel = min(lab, 0.95 * shape.closed_m)
        assert np.allclose(f["barrel.scale"], (barrel, 1, 1), atol=1e-9)
        assert np.allclose(f["barrel.position"], (0.5 * barrel, 0, 0), atol=1e-9)  # from A
        assert np.allclose(f["rod.scale"], (0.7 * lab, 1, 1), atol=1e-9)  # from 0.3 |AB| to B
        assert np.allclose(f["rod.position"], (0.65 * lab, 0, 0), atol=1e-9)
        assert f["barrel.wxyz"].tolist() == f["rod.wxyz"].tolist() == [1.0, 0.0, 0.0, 0.0]
        assert f["payload.scale"].tolist() == [1.0, 1.0, min(2.0, max(0.05, share))]
        beam = hit - origin
        assert np.allclose(f["laser_dot.position"], hit, atol=1e-12)
        assert np.allclose(f["laser_beam.position"], (origin + hit) / 2, atol=1e-12)
        assert f["laser_beam.scale"][0] == pytest.approx(float(np.linalg.norm(beam)), abs=1e-9)
        assert np.allclose(_rotate(f["laser_beam.wxyz"], (1, 0, 0)), beam / np.linalg.norm(beam), atol=1e-9)


def test_the_compiled_boom_segments_are_the_python_ones_exactly(machine):
    """The frame's boom segments run compiled (numba is a dependency) and give the plain
    function's floats bit for bit."""
    from awp_console.console import boom_kernel as bk

    shape = _shape(machine)
    compiled = bk.segments()
    assert compiled is not bk.boom_segments
    rng = np.random.default_rng(5)
    looks = np.array(geo.SECTION_LOOK, dtype=float)
    for _ in range(20):
        l3 = rng.uniform(shape.l3_min_m, machine.limits.joints.l3_m.max)
        spans = np.array(geo.section_spans(shape.lengths_m, shape.l3_min_m, l3), dtype=float)
        args = (looks, geo.SEGMENTS_PER_SECTION, *rng.uniform(-1, 1, 8).tolist(), l3, *rng.normal(0, 0.2, 3).tolist())
        a, b = (np.full(len(spans) * geo.SEGMENTS_PER_SECTION * bk.PER_SEGMENT, np.nan) for _ in range(2))
        compiled(a, spans, *args)
        bk.boom_segments(b, spans, *args)
        assert not np.isnan(a).any()
        assert a.tobytes() == b.tobytes()


def _state(k: int, step: float):
    """A slow or fast move: every joint and the deflection change by ``step`` times a sine."""
    s = math.sin(0.05 * k) * k * step
    joints = Joints(0.3 + s, -0.7 + 0.5 * s, 12.0 + 10 * s, 0.1 - s)
    return joints, np.array([0.01 * s, -0.02 * s, -0.05 + 0.03 * s]), 80.0 + 100 * s


def _check_browser_copy(machine, scene: TwinScene, joints, d, laser) -> None:
    """What viser holds for each moving part (what the browsers got) is the exact pose within
    the thresholds (and float32 / viser's own relative skip where they apply)."""
    shape = _shape(machine)
    t1, t2, l3, t5 = joints
    pose = geo.boom_pose(shape.L01_m, t1, t2, l3)
    p, q, sc, _ = geo.boom_instances(pose, shape.lengths_m, shape.l3_min_m, d)
    b = scene.boom
    assert np.abs(b.batched_positions - p).max() <= POSITION_TOL_M + F32 * np.abs(p).max()
    assert np.abs(b.batched_scales - sc).max() <= POSITION_TOL_M + F32 * np.abs(sc).max()
    assert _quat_angles(b.batched_wxyzs, q) <= ANGLE_TOL_RAD + 4 * F32
    assert np.allclose(scene.basket.position, pose.tip + d, rtol=VISER_RTOL, atol=POSITION_TOL_M)
    assert _angle(scene.basket.wxyz, _wxyz_z(t1 + t5)) <= ANGLE_TOL_RAD + 1e-12
    assert _angle(scene.turntable.wxyz, _wxyz_z(t1)) <= ANGLE_TOL_RAD + 1e-12
    # the lift cylinder: its rod's far end (in the lift frame) lands on pin B
    a_pin, b_pin = geo.lift_pins(shape.L01_m, t1, t2, *shape.mount)
    lab = float(np.linalg.norm(b_pin - a_pin))
    rod_end = np.asarray(scene.rod.position) + np.array([0.5 * scene.rod.scale[0], 0.0, 0.0])
    b_shown = np.asarray(scene.lift.position) + _rotate(scene.lift.wxyz, rod_end)
    reach = lab * ANGLE_TOL_RAD  # an orientation within the threshold moves a point this far
    assert np.abs(b_shown - b_pin).max() <= 3 * POSITION_TOL_M + VISER_RTOL * (np.abs(b_pin).max() + lab) + reach
    if laser is not None:
        assert np.allclose(scene.laser_dot.position, laser[1], rtol=VISER_RTOL, atol=POSITION_TOL_M)
        assert scene.laser_dot.visible and scene.laser_beam.visible


@pytest.mark.parametrize("step", [2e-6, 1e-4])  # creeping below the thresholds per frame; moving
def test_a_moving_boom_keeps_the_browser_copy_within_the_thresholds(machine, twin, step):
    _, scene = twin
    for k in range(200):
        joints, d, payload = _state(k, step)
        tip = geo.boom_pose(scene.L01, joints.theta1, joints.theta2, joints.l3).tip + d
        laser = (tip + (0.9, 0.0, -0.3), tip + (5.0, 0.1 * math.sin(k * step * 50), -0.3))
        scene.update(joints, d, payload, laser)
        _check_browser_copy(machine, scene, joints, d, laser)
    assert scene.payload.visible


def test_a_still_machine_sends_no_scene_messages(machine, twin):
    from viser_raw import RawClient

    server, scene = twin
    joints, d, payload = _state(0, 0.0)
    scene.update(joints, d, payload, None)
    url = f"http://127.0.0.1:{server.get_port()}"
    client = RawClient(url, origin=url).connect()
    try:
        time.sleep(1.0)  # the scene's initial state
        client.received = 0
        for k in range(60):  # a resting machine's numerical noise, far below a pixel
            wobble = 1e-7 * math.sin(k)
            j = Joints(joints.theta1 + wobble, joints.theta2 - wobble, joints.l3 + wobble, joints.theta5)
            with server.atomic():
                scene.update(j, d + wobble, payload + 1e-3 * wobble, None)
            time.sleep(1 / 120)
        time.sleep(0.5)
        assert client.received == 0, f"{client.received} message windows for a machine that did not move"
        moved = Joints(joints.theta1 + 0.01, joints.theta2, joints.l3, joints.theta5)
        with server.atomic():
            scene.update(moved, d, payload, None)
        deadline = time.monotonic() + 5.0
        while client.received == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert client.received > 0, "a slew of 0.01 rad reached no client"
    finally:
        client.close()


def _bitwise(a, b) -> bool:
    """``a`` and ``b`` hold the same values bit for bit (arrays: dtype, shape, bytes; NaN too)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (
            isinstance(a, np.ndarray)
            and isinstance(b, np.ndarray)
            and a.dtype == b.dtype
            and a.shape == b.shape
            and a.tobytes() == b.tobytes()
        )
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_bitwise(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(_bitwise(x, y) for x, y in zip(a, b))
    if isinstance(a, float):
        return type(b) is float and struct.pack("<d", a) == struct.pack("<d", b)
    return type(a) is type(b) and a == b


class _PythonRules:
    """The scene's per-frame rules as plain Python, as they ran before the compiled test
    (:func:`scene_kernel.moved_parts`), on a TwinScene's handles and the parts' floats (from a
    kernel frame of its own: the floats are held to the numpy geometry above): a position,
    scale or batch moved when its largest coordinate change (Python's ``max``) reaches the
    position threshold, an orientation when a quaternion of it turned by the angle threshold or
    more (a NaN turned); what was sent is recorded in ``sent``."""

    def __init__(self, scene: TwinScene):
        from awp_console.console.scene_kernel import SentFrame

        self.s = scene
        self.sent: dict[str, tuple[float, ...]] = {}
        self.frame = SentFrame(scene.shape, POSITION_TOL_M, ANGLE_TOL_RAD)

    @staticmethod
    def moved(new, old, tol) -> bool:
        return old is None or len(new) != len(old) or max(abs(a - b) for a, b in zip(new, old)) >= tol

    @staticmethod
    def turned(new, old, tol_rad) -> bool:
        if old is None or len(new) != len(old):
            return True
        cos_half = math.cos(tol_rad / 2)
        for i in range(0, len(new), 4):
            dot = new[i] * old[i] + new[i + 1] * old[i + 1] + new[i + 2] * old[i + 2] + new[i + 3] * old[i + 3]
            if not abs(dot) > cos_half:
                return True
        return False

    def changed(self, key, value, tol, moved=None) -> bool:
        if not (moved or self.moved)(value, self.sent.get(key), tol):
            return False
        self.sent[key] = value
        return True

    def pose(self, key, handle, position, wxyz) -> None:
        from awp_console.console import viser_setters as send

        if position is not None and self.changed(key + ".position", position, POSITION_TOL_M):
            send.set_position(handle, position)
            self.sent[key + ".position"] = tuple(handle.position.tolist())
        if wxyz is not None and self.changed(key + ".wxyz", wxyz, ANGLE_TOL_RAD, self.turned):
            send.set_wxyz(handle, wxyz)
            self.sent[key + ".wxyz"] = tuple(handle.wxyz.tolist())

    def place(self, key, handle, position, wxyz, scale) -> None:
        from awp_console.console import viser_setters as send

        self.pose(key, handle, position, wxyz)
        if self.changed(key + ".scale", scale, POSITION_TOL_M):
            send.set_prop(handle, "scale", scale)

    def update(self, joints, tip_deflection, payload_kg: float, laser) -> None:
        from awp_console.console import viser_setters as send

        s = self.s
        k = s.exaggeration
        d = tuple(float(v) * k for v in tip_deflection)
        share = payload_kg / s.m.rated_payload_kg
        f = _parts(self.frame, joints.theta1, joints.theta2, joints.l3, joints.theta5, d, share, laser)

        def v(key):
            return tuple(f[key].tolist())

        self.pose("turntable", s.turntable, None, v("turntable.wxyz"))
        if self.changed("boom.positions", v("boom.positions"), POSITION_TOL_M):
            send.set_array(s.boom, "batched_positions", f["boom.positions"].astype(np.float32).reshape(-1, 3))
        if self.changed("boom.wxyzs", v("boom.wxyzs"), ANGLE_TOL_RAD, self.turned):
            send.set_array(s.boom, "batched_wxyzs", f["boom.wxyzs"].astype(np.float32).reshape(-1, 4))
        if self.changed("boom.scales", v("boom.scales"), POSITION_TOL_M):
            send.set_array(s.boom, "batched_scales", f["boom.scales"].astype(np.float32).reshape(-1, 3))
        self.pose("lift", s.lift, v("lift.position"), v("lift.wxyz"))
        for name in ("barrel", "rod"):
            self.place(name, getattr(s, name), v(name + ".position"), v(name + ".wxyz"), v(name + ".scale"))
        self.pose("basket", s.basket, v("basket.position"), v("basket.wxyz"))
        if self.changed("payload.scale", v("payload.scale"), POSITION_TOL_M):
            send.set_prop(s.payload, "scale", v("payload.scale"))
        s.payload.visible = payload_kg > 0
        if laser is None:
            s.laser_dot.visible = s.laser_beam.visible = False
        else:
            self.pose("laser_dot", s.laser_dot, v("laser_dot.position"), None)
            beam = ("laser_beam.position", "laser_beam.wxyz", "laser_beam.scale")
            self.place("laser_beam", s.laser_beam, *map(v, beam))
            s.laser_dot.visible = s.laser_beam.visible = True


def _frames(n: int):
    """Inputs a scene meets: dither around the thresholds at rest, creep below them per frame,
    moves, jumps, NaN readings, the payload coming and going, the laser on and off."""
    rng = np.random.default_rng(11)
    j = np.array([0.3, -0.7, 12.0, 0.1])
    d = np.array([0.01, -0.02, -0.05])
    payload = 80.0
    for k in range(n):
        phase = (k // 50) % 4
        if phase == 0:  # rest: sensor dither at about the thresholds
            jj = j + rng.normal(0, [4e-4, 4e-4, 3e-3, 4e-4])
            dd = d + rng.normal(0, 2e-3, 3)
        elif phase == 1:  # creep: a fraction of a threshold a frame
            j = j + [1e-4, -1e-4, 1e-3, 2e-4]
            jj, dd = j, d + 1e-4 * k
        elif phase == 2:  # moving
            j = j + [0.01, 0.005, 0.05, -0.01]
            jj, dd = j, d * math.cos(0.2 * k)
        else:  # jumps
            jj = j + rng.uniform(-0.5, 0.5, 4) * [1, 0.3, 4, 1] if k % 7 == 0 else j
            dd = d
        jj = jj.copy()
        if k % 37 == 5:
            jj[k % 4] = math.nan
        if k % 41 == 9:
            dd = dd.copy()
            dd[1] = math.nan
        if k % 60 == 30:
            payload = 0.0 if payload else 120.0 + k
        joints = Joints(*(float(v) for v in jj))
        tip = geo.boom_pose(12.0 * math.cos(0), 0.3, -0.7, 12.0).tip
        laser = None if (k // 23) % 3 == 0 else (tip + (0.9, 0.0, -0.3), tip + (5.0, 0.01 * (k % 9), -0.3))
        yield joints, dd, payload + 1e-3 * k, laser


def test_the_compiled_frame_sends_what_the_python_rules_sent(machine):
    """Frame for frame, the scene's compiled step queues the same scene messages, in the same
    order, and leaves every handle as the Python rules did: over dither, creep, moves, jumps,
    NaN readings, the payload and the laser coming and going (900 frames)."""
    import viser

    from awp_console.console import scene_kernel
    from awp_console.console.access import OriginPolicy
    from awp_console.console.web import Site

    assert scene_kernel.kernels()["scene_step"] is not scene_kernel.scene_step  # compiled (numba is a dependency)
    servers, scenes, logs, sites = [], [], [], []
    try:
        for _ in range(2):
            server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
            servers.append(server)
            sites.append(Site(server, OriginPolicy.for_console("127.0.0.1", server.get_port()), dict, _ignore, _ignore))
            scenes.append(TwinScene(server.scene, machine, load_building()))
            log: list = []
            ws = server._websock_server
            ws.queue_message = (lambda q, log: lambda m: (log.append(m), q(m))[1])(ws.queue_message, log)
            logs.append(log)
        new, ref = scenes[0], _PythonRules(scenes[1])
        sends = 0
        for n, (joints, d, payload, laser) in enumerate(_frames(900)):
            for log in logs:
                log.clear()
            new.update(joints, d, payload, laser)
            ref.update(joints, d, payload, laser)
            a = [(type(m).__name__, vars(m)) for m in logs[0]]
            b = [(type(m).__name__, vars(m)) for m in logs[1]]
            assert len(a) == len(b) and all(_bitwise(x, y) for x, y in zip(a, b)), f"frame {n}: {a} != {b}"
            assert _bitwise(new.sent(), ref.sent), f"frame {n}"
            sends += len(a)
        assert sends > 2000, sends  # (most frames of the moves sent something)
    finally:
        for site in sites:
            site.close()
        for server in servers:
            server.stop()


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, tuple):
        return isinstance(b, tuple) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


@pytest.mark.filterwarnings("ignore:No `image_root` provided")  # (viser's, on both paths)
def test_the_fast_gui_setters_hold_and_queue_what_visers_own_setters_do(twin):
    """viser_setters' plot data and markdown setters against viser's: the same values held, the
    same update messages queued (an unchanged text: none), for plots of every length and texts
    with and without an inlined image; a removed handle refuses both."""
    from awp_console.console import viser_setters as send

    server, _ = twin
    gui = server.gui
    ws = gui._websock_interface
    queued: list = []
    ws.queue_message = lambda m, orig=ws.queue_message: (queued.append(m), orig(m))[1]
    plots_ = [gui.add_uplot(data=(np.zeros(2), np.zeros(2)), series=({"label": "t"}, {"label": "a"})) for _ in range(2)]
    texts = [gui.add_markdown("start") for _ in range(2)]
    try:
        rng = np.random.default_rng(21)
        for k in range(60):
            n = (2, 10, 300, 0)[k % 4]
            data = (np.arange(n, dtype=np.float32) * 0.1,) + tuple(rng.standard_normal(n) for _ in range(1 + k % 3))
            text = ("same", f"**{k}** m/s^2", "![dot](data:image/png;base64,AAAA) x")[k % 3] if k % 5 else "same"
            for fast, handle, h_text in ((True, plots_[0], texts[0]), (False, plots_[1], texts[1])):
                before = len(queued)
                if fast:
                    send.set_plot_data(handle, tuple(a.copy() for a in data))
                    send.set_markdown(h_text, text)
                else:
                    handle.data = tuple(a.copy() for a in data)
                    h_text.content = text
                msgs = [(type(m).__name__, m.updates) for m in queued[before:]]
                if fast:
                    fast_msgs = msgs
            assert len(fast_msgs) == len(msgs) and all(_same(a, b) for a, b in zip(fast_msgs, msgs)), f"step {k}"
            assert _same(plots_[0].data, plots_[1].data) and all(a.dtype == np.float64 for a in plots_[0].data)
            assert texts[0].content == texts[1].content and texts[0]._markdown == texts[1]._markdown
        plots_[0].remove()
        texts[0].remove()
        with pytest.raises(RuntimeError, match="removed"):
            send.set_plot_data(plots_[0], (np.zeros(2), np.zeros(2)))
        with pytest.raises(RuntimeError, match="removed"):
            send.set_markdown(texts[0], "x")
    finally:
        del ws.queue_message
        for h in (plots_[1], texts[1]):
            h.remove()


def test_the_fast_setters_hold_and_queue_what_visers_own_setters_do(twin):
    """viser_setters's setters against viser's: the same skips (np.allclose, equal values), the same
    state held, the same messages queued, for steps from exact repeats to large moves."""
    from awp_console.console import viser_setters as send

    server, _ = twin
    s = server.scene
    queued: list = []
    s._queue_scene_message = lambda m, orig=s._queue_scene_message: (queued.append(m), orig(m))[1]
    try:
        pair = {
            k: (s.add_box(f"/fast/{k}", dimensions=(1, 1, 1)), s.add_box(f"/viser/{k}", dimensions=(1, 1, 1)))
            for k in ("a", "b")
        }
        v = np.zeros((18, 3), dtype=np.float32)
        batched = tuple(
            s.add_batched_meshes_simple(
                f"/{side}/boom",
                vertices=np.eye(3, dtype=np.float32),
                faces=np.array([[0, 1, 2]], dtype=np.uint32),
                batched_wxyzs=np.tile((1.0, 0.0, 0.0, 0.0), (18, 1)),
                batched_positions=v,
                batched_scales=v + 1,
            )
            for side in ("fast", "viser")
        )
        rng = np.random.default_rng(15)
        pos, q, scale = np.array([12.0, -3.0, 20.0]), np.array([1.0, 0.0, 0.0, 0.0]), 1.0
        sent = 0
        for k in range(400):
            step = (0.0, 1e-12, 1e-7, 2e-4, 1e-3, 0.3)[k % 6]  # repeats, within allclose, moves
            pos = pos + step * rng.standard_normal(3) * (k % 5 != 0)
            q = q + step * rng.standard_normal(4)
            q = q / np.linalg.norm(q)
            scale = scale + step * (k % 2)
            arr = (pos[None, :] + np.arange(18)[:, None] * step).astype(np.float32)
            before = len(queued)
            fast, slow = pair["a"][0], pair["a"][1]
            sent += send.set_position(fast, tuple(pos.tolist()))
            slow.position = tuple(pos.tolist())
            send.set_wxyz(fast, tuple(q.tolist()))
            slow.wxyz = tuple(q.tolist())
            send.set_prop(fast, "scale", (scale, 1.0, 1.0))
            slow.scale = (scale, 1.0, 1.0)
            send.set_array(batched[0], "batched_positions", arr.copy())
            batched[1].batched_positions = arr.copy()
            new = queued[before:]
            fast_msgs = [m for m in new if m.name.startswith("/fast/")]
            slow_msgs = [m for m in new if m.name.startswith("/viser/")]
            assert len(fast_msgs) == len(slow_msgs), f"step {k}: {fast_msgs} vs {slow_msgs}"
            for a, b in zip(fast_msgs, slow_msgs):
                assert type(a) is type(b)
                fa = {n: x for n, x in vars(a).items() if n != "name" and not n.startswith("_")}
                fb = {n: x for n, x in vars(b).items() if n != "name" and not n.startswith("_")}
                assert _same(fa, fb), f"step {k}: {a} vs {b}"
            assert np.array_equal(fast.position, slow.position) and np.array_equal(fast.wxyz, slow.wxyz)
            assert fast.scale == slow.scale
            assert np.array_equal(batched[0].batched_positions, batched[1].batched_positions)
        assert 100 < sent < 400  # both kinds of step were met: sent and skipped
    finally:
        del s._queue_scene_message
        for h in [h for p in pair.values() for h in p] + list(batched):
            h.remove()


def test_a_resting_twin_s_sensor_dither_sends_almost_no_scene_messages(machine):
    """The twin at rest, as the console shows it: the joints from its quantised, noisy sensors
    (theta2 from L_AB dithers over 5e-4 rad, the telescope over 4 mm). With thresholds below
    that dither a still machine sent 5.4 scene values a frame; the shown parts must hold still."""
    from awp_console.console.app import Console, ServeOptions
    from awp_console.console.telemetry import actual_tip
    from awp_console.link import open_link

    c = Console(machine, open_link("twin", machine), ServeOptions(port=0), port=0)
    try:
        for _ in range(300):  # settle
            c.loop.step()
        sent, frames = 0, 0
        for k in range(1500):  # 15 s at 100 Hz, a frame every third tick (30 Hz)
            c.loop.step()
            if k % 3 == 0:
                before = c.scene.sent()
                c.display._push_scene(c.loop.latest, actual_tip(c.loop.latest))  # as a watched frame
                sent += sum(1 for key, v in c.scene.sent().items() if before.get(key) != v)
                frames += 1
        assert sent / frames < 0.3, f"{sent} scene values sent in {frames} frames of a machine at rest"
    finally:
        c.server.stop()


def test_a_console_nobody_watches_builds_no_scene(machine):
    """No browser connected: the display frame skips the scene and the plots (5 of an idle
    console's 11 % CPU); the texts and the alarm still run."""
    from awp_console.console.app import Console, ServeOptions
    from awp_console.link import open_link

    c = Console(machine, open_link("twin", machine), ServeOptions(port=0), port=0)
    try:
        c.loop.step()
        c.loop.link.set_payload(100.0)  # the payload box would be resent
        assert not c.server._websock_server._live_connections
        before = c.scene.sent()
        for n in range(30):
            for _ in range(3):
                c.loop.step()
            assert c.display.push_frame(n)
        assert c.scene.sent() == before
        assert c.ui.status.content  # the status text was built
    finally:
        c.server.stop()


def test_a_bare_websocket_connection_counts_as_watching(machine):
    """A connection that has not sent its camera yet (a page loading, a protocol-level client)
    gets the broadcast scene: it is not in viser's client list, but the scene is built for it."""
    from awp_console.console.app import Console, ServeOptions
    from awp_console.console.browser import Watcher, wait_for
    from awp_console.link import open_link

    c = Console(machine, open_link("twin", machine), ServeOptions(port=0), port=0)
    w = Watcher(c.url).start()
    try:
        assert wait_for(lambda: bool(c.server._websock_server._live_connections), 20)
        assert not c.server.get_clients()
        c.loop.step()
        c.display.push_frame(0)
        c.server.flush()
        assert wait_for(lambda: w.messages > 0, 10)
        c.loop.link.set_payload(60.0)  # the payload box shrinks: a scene message
        before = c.scene.sent()
        for _ in range(200):  # the load cell and the payload shown follow within 2 s
            c.loop.step()
        c.display.push_frame(1)
        assert c.scene.sent() != before, "the scene was not built for a connected watcher"
    finally:
        w.stop()
        c.server.stop()
