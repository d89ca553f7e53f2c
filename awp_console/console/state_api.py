"""The console's read-only state as one JSON object (``GET /awp/state``, ``/awp/state/ws``).

:func:`state_dict` is pure: a runtime snapshot plus who holds control, the enable reason and the
console's own alarm lines in, a dict of plain numbers and strings out (fixed keys: ``kind``,
``t_s``, ``holder``, ``mode``, ``enabled``, ``reason``, ``joints``, ``tip``, ``demands``, ``alarms``,
``faults``; ``awp-console watch`` prints all but ``kind``). ``reason`` is the controller's own
(``ControllerStatus.reason``) when it has one, else the console's enable reason.
"""

from __future__ import annotations

import json
import math

#: the state stream's rate (the watch client reads it)
STREAM_HZ = 20.0
STATE_PATH = "/awp/state"
STATE_WS_PATH = "/awp/state/ws"
KIND = "awp-console-state"


def _num(v: float, nd: int = 6) -> float | None:
    return round(float(v), nd) if v is not None and math.isfinite(v) else None


def _fault_text(f) -> str:
    text = getattr(f, "text", None)
    if text is not None and hasattr(f, "spn"):
        return f"{text} (SPN {f.spn} FMI {f.fmi})"
    return str(f)


def state_dict(snap, holder: str | None, enable_reason: str, console_alarms: tuple[str, ...] = ()) -> dict:
    """The state of one tick; ``snap`` None before the first tick. Missing numbers are null."""
    out = {
        "kind": KIND,
        "t_s": None,
        "holder": holder,
        "mode": None,
        "enabled": False,
        "reason": enable_reason,
        "joints": None,
        "tip": None,
        "demands": {"slew_m3s": 0.0, "lift_m3s": 0.0, "tele_m3s": 0.0, "yaw_m3s": 0.0},
        "alarms": list(console_alarms),
        "faults": [],
    }
    if snap is None:
        return out
    out["t_s"] = _num(snap.t_s)
    d = snap.demands
    out["demands"] = {
        "slew_m3s": _num(d.slew_m3s, 9),
        "lift_m3s": _num(d.lift_m3s, 9),
        "tele_m3s": _num(d.tele_m3s, 9),
        "yaw_m3s": _num(d.yaw_m3s, 9),
    }
    faults = [str(f) for f in snap.faults]
    st = snap.status
    if st is not None:
        j = st.joints
        tip = st.tip
        out["mode"] = st.mode
        out["enabled"] = bool(st.enabled)
        out["reason"] = getattr(st, "reason", None) or enable_reason
        out["joints"] = {
            "theta1_deg": _num(math.degrees(j.theta1)),
            "theta2_deg": _num(math.degrees(j.theta2)),
            "l3_m": _num(j.l3),
            "theta5_deg": _num(math.degrees(j.theta5)),
        }
        out["tip"] = {"x_m": _num(tip.x), "y_m": _num(tip.y), "z_m": _num(tip.z)}
        out["alarms"] = list(st.alarms) + list(console_alarms)
        if st.estop_latched:
            out["alarms"].insert(0, "e-stop latched")
        active = getattr(st, "faults_active", None) or ()
        faults = [str(f) for f in st.faults] + [_fault_text(f) for f in active] + faults
    out["faults"] = list(dict.fromkeys(faults))
    return out


def encode(state: dict) -> bytes:
    return json.dumps(state, separators=(",", ":"), allow_nan=False).encode("utf-8")
