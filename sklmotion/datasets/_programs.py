"""The motion programs of :mod:`sklmotion.datasets.motions`: the joint-angle channels and
root terms of each motion kind over its phase, the gait cycle they share, and the stairs'
footprints and inverse kinematics. :func:`sklmotion.datasets.motions.make_motion` turns
them into skinned motions.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.interpolate import PchipInterpolator
from scipy.ndimage import gaussian_filter1d, minimum_filter1d

# Length in seconds of each motion at cadence 1.
DURATION = {
    "walk": 2.8, "jog": 2.4, "jump": 2.6, "long_jump": 2.8, "bend_pick_up": 3.2,
    "duck": 3.0, "push": 3.0, "upstairs": 3.0, "downstairs": 2.8, "run_to_walk": 3.4,
}

_FINE = np.linspace(0.0, 1.0, 2001)  # phase grid for integrating rates
#: Joint ranges (degrees) the programs are clipped to: human limits, and where linear
#: blend skinning still keeps the skin plausible (no collapse behind knee or elbow).
RANGE = {"hip": (-45.0, 90.0), "knee": (0.0, 100.0), "ankle": (-45.0, 30.0),
          "shoulder": (-70.0, 110.0), "elbow": (0.0, 120.0)}
_STAIR_TREAD, _STAIR_RISE = 0.28, 0.17  # m: a standard staircase


# ---------------------------------------------------------------------- program helpers


def _smooth(u, a: float, b: float):
    """Smoothstep from 0 (u <= a) to 1 (u >= b)."""
    x = np.clip((np.asarray(u, dtype=float) - a) / (b - a), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _bump(x, power: float):
    """A smooth periodic bump, 1 at x = 0 (mod 2 pi), 0 at x = pi."""
    return ((1.0 + np.cos(x)) / 2.0) ** power


def _keys(u, knots, values):
    """Shape-preserving (PCHIP) interpolation of keyframes over the phase."""
    return PchipInterpolator(np.asarray(knots, float), np.asarray(values, float))(u)


def _integral(rate, u):
    """Cumulative integral over the phase of ``rate(u)`` (a function), evaluated at ``u``."""
    vals = cumulative_trapezoid(np.broadcast_to(rate(_FINE), _FINE.shape), _FINE, initial=0.0)
    return np.interp(u, _FINE, vals)


def _flight(u, start: float, end: float, height: float):
    """Ballistic parabola of the given peak height between phases ``start`` and ``end``."""
    x = np.clip((u - start) / (end - start), 0.0, 1.0)
    return height * 4.0 * x * (1.0 - x)


def _add(ch: dict, key: str, value) -> None:
    ch[key] = ch.get(key, 0.0) + value


def _blend(a: dict, b: dict, w) -> dict:
    """Channel-wise ``(1 - w) a + w b``."""
    return {k: (1.0 - w) * a.get(k, 0.0) + w * b.get(k, 0.0) for k in set(a) | set(b)}


def _window(x, start: float, peak: float, end: float):
    """Raised-cosine bump over the cyclic interval ``[start, end]`` of ``x`` in [0, 1),
    rising from 0 to 1 at ``peak`` and back to 0 (smooth, zero slope at both ends)."""
    t = np.mod(np.asarray(x, dtype=float) - start, 1.0)
    span, top = np.mod(end - start, 1.0), np.mod(peak - start, 1.0)
    rise = (1.0 - np.cos(np.pi * np.clip(t / top, 0.0, 1.0))) / 2.0
    fall = (1.0 + np.cos(np.pi * np.clip((t - top) / (span - top), 0.0, 1.0))) / 2.0
    return np.where(t < top, rise, np.where(t < span, fall, 0.0))


def _thigh_cycle(x, amp: float, duty: float):
    """Thigh angle over one leg cycle ``x`` in [0, 1): swing on ``[0, 1 - duty)``, then stance.

    In stance the thigh sweeps back at a constant rate from ``+amp`` to ``-amp``, so the
    planted foot passes under the body at a steady speed. The swing is the cubic with that
    same rate at both ends: the leg swings forward, overshoots a little and retracts
    before it lands, so the foot meets the ground moving back, as a person's does. (A
    sine thigh lands the foot while it still swings forward: the foot lock then drags the
    body backwards at every step.)
    """
    x = np.asarray(x, dtype=float)
    swing = 1.0 - duty
    slope = -2.0 * amp / duty
    t = np.clip(x / swing, 0.0, 1.0)
    h00, h01 = 2 * t**3 - 3 * t**2 + 1, -2 * t**3 + 3 * t**2
    h10, h11 = t**3 - 2 * t**2 + t, t**3 - t**2
    in_swing = -amp * h00 + amp * h01 + slope * swing * (h10 + h11)
    return np.where(x < swing, in_swing, amp + slope * (x - swing))


def _gait(c, *, hip_amp, hip_off=0.0, knee_amp, knee_stance=10.0, arm_amp, elbow,
          elbow_amp=10.0, twist=5.0, foot_amp=15.0, duty: float | None = None) -> dict:
    """Joint channels of a walking/running cycle at gait angle ``c`` (left leg; right +pi).

    ``thigh`` is the thigh's forward angle from the vertical, ``foot`` the sole's pitch
    (toe up positive), both in the heading frame; ``knee``/``elbow`` are flexion.
    ``duty``, for a walk, is the share of a cycle a foot stands (over 0.5: double support):
    the thigh then sweeps back at a steady rate while the foot stands
    (:func:`_thigh_cycle`). ``None``, for a run, swings the thigh as a sine: the foot
    lands while it still swings forward, with the body in flight. Each leg's swing is
    centred on its gait angle 0 (mod 2 pi), where its thigh passes the vertical going
    forward.
    """
    ch = {}
    for side, shift in (("l", 0.0), ("r", np.pi)):
        cc = c + shift
        if duty is None:  # a run: sine swing, the foot lands on the way down from flight
            ch[f"{side}_thigh"] = hip_off + hip_amp * np.sin(cc)
            ch[f"{side}_knee"] = (3.0 + knee_stance * _bump(cc - np.pi / 2 - 0.6, 2)
                                  + knee_amp * _bump(cc + 0.35, 3))
            ch[f"{side}_foot"] = foot_amp * (0.7 * _bump(cc - np.pi / 2 + 0.3, 4)
                                             - _bump(cc + np.pi / 2 + 0.25, 4))
        else:
            x = np.mod((cc + np.pi * (1.0 - duty)) / (2 * np.pi), 1.0)  # 0 at lift-off
            swing = 1.0 - duty
            ch[f"{side}_thigh"] = hip_off + _thigh_cycle(x, hip_amp, duty)
            ch[f"{side}_knee"] = (3.0 + knee_stance * _window(x, swing - 0.02, swing + 0.1,
                                                               swing + 0.3)
                                  + knee_amp * _window(x, 0.9, 0.35 * swing, 0.92 * swing))
            ch[f"{side}_foot"] = foot_amp * (0.7 * _window(x, swing - 0.2, swing - 0.01,
                                                           swing + 0.07)
                                             - _window(x, 0.85, 0.02, 0.3 * swing))
        ch[f"{side}_shoulder"] = -arm_amp * np.sin(cc)
        ch[f"{side}_elbow"] = elbow + elbow_amp * (1.0 - np.sin(cc)) / 2.0
    ch["pelvis_yaw"] = -twist * np.sin(c)
    return ch


def _stride_length(leg: float, hip_amp_deg: float) -> float:
    """Distance of one gait cycle (two steps) for a given thigh swing amplitude."""
    return 4.0 * leg * np.sin(np.deg2rad(hip_amp_deg)) * 0.9


def _posture(ch: dict, st: dict, extra: float = 0.0) -> None:
    lean = st["lean"] + extra
    _add(ch, "spine", 0.6 * lean)
    _add(ch, "chest", 0.4 * lean)
    _add(ch, "neck", -0.7 * lean)


def _walk_params(st: dict) -> dict:
    return dict(hip_amp=21.0 * st["stride"], hip_off=2.0, knee_amp=55.0 * st["knee_lift"],
                knee_stance=12.0, arm_amp=18.0 * st["arm_swing"], elbow=st["elbow"],
                elbow_amp=12.0 * st["arm_swing"], twist=5.0 * st["stride"], foot_amp=15.0,
                duty=0.62)


def _jog_params(st: dict) -> dict:
    return dict(hip_amp=29.0 * st["stride"], hip_off=8.0, knee_amp=88.0 * st["knee_lift"],
                knee_stance=25.0, arm_amp=28.0 * st["arm_swing"], elbow=75.0 + 0.5 * st["elbow"],
                elbow_amp=15.0 * st["arm_swing"], twist=7.0 * st["stride"], foot_amp=20.0)


def _gait_angle(u, cycles_rate):
    return 2.0 * np.pi * _integral(cycles_rate, u)


# ------------------------------------------------------------------------ the programs
# Each program maps the phase u (n,) to channels (degrees) and root terms: "travel" (m,
# cumulative forward distance), "heading" (degrees, positive turns left), "flight" (m) and,
# for stairs, "stairs" (tread, rise, steps) with "<side>_ankle_path" footprints in place
# of the leg channels. `leg` is the subject's leg length in metres.


def _walk(u, st, leg):
    cycles = 2.5
    p = _walk_params(st)
    ch = _gait(2 * np.pi * cycles * u, **p)
    _posture(ch, st)
    ch["travel"] = _stride_length(leg, p["hip_amp"]) * cycles * u
    ch["heading"] = 35.0 * st["turn"] * _smooth(u, 0.0, 1.0)
    return ch


def _jog(u, st, leg):
    cycles = 3.5
    p = _jog_params(st)
    c = 2 * np.pi * cycles * u
    ch = _gait(c, **p)
    _posture(ch, st, extra=8.0)
    ch["travel"] = 1.3 * _stride_length(leg, p["hip_amp"]) * cycles * u
    ch["heading"] = -40.0 * st["turn"] * _smooth(u, 0.0, 1.0)
    ch["flight"] = 0.05 * st["bounce"] * np.clip(np.sin(2 * c - 0.4), 0.0, None) ** 2
    return ch


def _jump(u, st, leg):
    k = st["crouch"]
    knots = [0.0, 0.15, 0.32, 0.40, 0.47, 0.58, 0.66, 0.76, 0.90, 1.0]
    ch = {}
    thigh = _keys(u, knots, [2, 2, 45 * k, 62 * k, -4, 12, 28, 58 * k, 10, 2])
    knee = _keys(u, knots, [4, 4, 85 * k, 105 * k, 4, 30, 40, 95 * k, 15, 4])
    foot = _keys(u, knots, [0, 0, 0, 0, -35, -20, -10, 0, 0, 0])
    arm = st["arm_swing"]
    shoulder = _keys(u, knots, [0, -10, -45 * arm, -60 * arm, 115, 95, 40, -15, 0, 0])
    elbow = _keys(u, knots, [st["elbow"], st["elbow"], 20, 15, 15, 25, 35, 45, 25,
                             st["elbow"]])
    for s in "lr":
        ch[f"{s}_thigh"], ch[f"{s}_knee"], ch[f"{s}_foot"] = thigh, knee, foot
        ch[f"{s}_shoulder"], ch[f"{s}_elbow"] = shoulder, elbow
    ch["pelvis_pitch"] = _keys(u, knots, [0, 0, 25 * k, 35 * k, 0, 5, 12, 32 * k, 6, 0])
    ch["spine"] = _keys(u, knots, [0, 0, 10, 12, -5, 0, 5, 12, 4, 0])
    ch["neck"] = -0.6 * (ch["pelvis_pitch"] + ch["spine"])
    _posture(ch, st)
    take_off, landing = 0.46, 0.67
    height = 0.30 * st["bounce"] * leg / 0.86
    ch["flight"] = _flight(u, take_off, landing, height)
    ch["travel"] = 0.45 * st["stride"] * leg / 0.86 * _smooth(u, take_off - 0.04, landing)
    ch["heading"] = 50.0 * st["turn"] * _smooth(u, take_off - 0.04, landing + 0.06)
    return ch


def _long_jump(u, st, leg):
    k = st["crouch"]
    p = _jog_params(st)
    run_end = 0.45
    cycles = 1.75  # run-up strides, ending with the left leg driving forward
    run = _gait(2 * np.pi * cycles * u / run_end, **p)
    knots = [0.40, 0.47, 0.53, 0.62, 0.71, 0.78, 0.88, 1.0]
    jump = {
        "l_thigh": _keys(u, knots, [35, 55, 70, 72, 75 * k, 55 * k, 15, 2]),
        "r_thigh": _keys(u, knots, [-15, -20, 20, 62, 75 * k, 55 * k, 15, 2]),
        "l_knee": _keys(u, knots, [40, 60, 50, 35, 40 * k, 100 * k, 20, 4]),
        "r_knee": _keys(u, knots, [20, 40, 80, 45, 40 * k, 100 * k, 20, 4]),
        "l_foot": _keys(u, knots, [0, 5, 10, 15, 20, 0, 0, 0]),
        "r_foot": _keys(u, knots, [-20, -30, 0, 10, 20, 0, 0, 0]),
        "l_shoulder": _keys(u, knots, [-30, 80, 120, 100, 60, -10, 0, 0]),
        "r_shoulder": _keys(u, knots, [30, 80, 120, 100, 60, -10, 0, 0]),
        "l_elbow": _keys(u, knots, [80, 40, 20, 20, 20, 35, 25, st["elbow"]]),
        "r_elbow": _keys(u, knots, [80, 40, 20, 20, 20, 35, 25, st["elbow"]]),
        "pelvis_pitch": _keys(u, knots, [8, 5, 5, 15, 22 * k, 28 * k, 5, 0]),
        "spine": _keys(u, knots, [8, 0, -5, 10, 20, 15, 3, 0]),
    }
    jump["neck"] = -0.6 * (jump["pelvis_pitch"] + jump["spine"])
    ch = _blend(run, jump, _smooth(u, 0.38, 0.47))
    _posture(ch, st)
    take_off, landing = 0.47, 0.71
    scale = leg / 0.86
    run_dist = 1.3 * _stride_length(leg, p["hip_amp"]) * cycles
    jump_dist = 2.2 * st["stride"] * scale
    ch["travel"] = _keys(u, [0.0, run_end, landing, 0.85, 1.0],
                         [0.0, run_dist, run_dist + jump_dist, run_dist + jump_dist + 0.2,
                          run_dist + jump_dist + 0.25])
    ch["flight"] = _flight(u, take_off, landing, 0.45 * st["bounce"] * scale)
    ch["heading"] = (20.0 * _smooth(u, 0.0, run_end) + 12.0 * _smooth(u, landing, 1.0)) * \
        st["turn"]
    return ch


def _bend_pick_up(u, st, leg):
    k = st["crouch"]
    p = _walk_params(st)

    def stepping(x):  # walk in, stop, bend, then a step while turning away
        return (1.0 - _smooth(x, 0.18, 0.3)
                + 0.6 * _smooth(x, 0.74, 0.84) * (1.0 - _smooth(x, 0.95, 1.0)))

    cycles_rate = 1.0 / 0.32  # one gait cycle in the walk-in
    steps = stepping(u)
    gait = _gait(2 * np.pi * cycles_rate * u, **p)
    ch = {key: steps * v for key, v in gait.items()}
    knots = [0.0, 0.28, 0.40, 0.50, 0.58, 0.68, 0.80, 1.0]
    pitch = _keys(u, knots, [0, 0, 25 * k, 45 * k, 45 * k, 25 * k, 0, 0])
    spine = _keys(u, knots, [0, 0, 12, 22, 22, 12, 0, 0])
    chest = _keys(u, knots, [0, 0, 8, 12, 12, 8, 0, 0])
    bend_thigh = _keys(u, knots, [0, 0, 20 * k, 42 * k, 42 * k, 20 * k, 0, 0])
    bend_knee = _keys(u, knots, [0, 0, 35 * k, 72 * k, 72 * k, 35 * k, 0, 0])
    tilt = pitch + spine + chest  # the arms hang from the bent trunk, then reach
    reach = _keys(u, knots, [0, 0, 15, 35, 35, 15, 0, 0])
    ch["pelvis_pitch"] = pitch
    _add(ch, "spine", spine)
    _add(ch, "chest", chest)
    _add(ch, "neck", -0.35 * tilt)
    for s in "lr":
        _add(ch, f"{s}_thigh", bend_thigh)
        _add(ch, f"{s}_knee", bend_knee)
        _add(ch, f"{s}_shoulder", (1.0 - steps) * (tilt + reach))
    _posture(ch, st)
    stride = _stride_length(leg, p["hip_amp"])
    ch["travel"] = _integral(lambda x: stride * cycles_rate * stepping(x), u)
    ch["heading"] = (60.0 * _smooth(u, 0.62, 1.0) + 10.0 * _smooth(u, 0.0, 0.3)) * st["turn"]
    return ch


def _duck(u, st, leg):
    cycles = 2.5
    p = _walk_params(st)
    e = _smooth(u, 0.18, 0.42) * (1.0 - _smooth(u, 0.62, 0.85)) * st["crouch"]
    ch = _gait(2 * np.pi * cycles * u, **{**p, "hip_amp": p["hip_amp"] * (1 - 0.25 * e)})
    ch["pelvis_pitch"] = 25.0 * e
    _add(ch, "spine", 25.0 * e)
    _add(ch, "chest", 15.0 * e)
    _add(ch, "neck", -40.0 * e)
    for s in "lr":
        _add(ch, f"{s}_thigh", 30.0 * e)
        _add(ch, f"{s}_knee", 50.0 * e)
        _add(ch, f"{s}_shoulder", 45.0 * e)
        _add(ch, f"{s}_elbow", 30.0 * e)
    _posture(ch, st)
    stride = _stride_length(leg, p["hip_amp"])
    ch["travel"] = _integral(lambda x: stride * cycles * (1 - 0.3 * _smooth(x, 0.18, 0.42)
                                                          * (1 - _smooth(x, 0.62, 0.85))), u)
    ch["heading"] = -30.0 * st["turn"] * _smooth(u, 0.0, 1.0)
    return ch


def _push(u, st, leg):
    p = _walk_params(st)
    amp = 1.0 - 0.55 * _smooth(u, 0.15, 0.35) - 0.45 * _smooth(u, 0.85, 1.0)
    cycles_rate = 2.4
    c = _gait_angle(u, lambda x: cycles_rate * np.ones_like(x))
    ch = _gait(c, **{**p, "hip_amp": p["hip_amp"] * amp})
    up = _smooth(u, 0.12, 0.32) * (1.0 - _smooth(u, 0.85, 1.0))
    knots = [0.0, 0.12, 0.32, 0.45, 0.68, 0.85, 1.0]
    shoulder = _keys(u, knots, [0, 0, 75, 80, 88, 80, 30])
    elbow = _keys(u, knots, [st["elbow"], st["elbow"], 100, 95, 15, 20, st["elbow"]])
    for s in "lr":
        ch[f"{s}_shoulder"] = (1 - up) * ch[f"{s}_shoulder"] + up * shoulder
        ch[f"{s}_elbow"] = (1 - up) * ch[f"{s}_elbow"] + up * elbow
        ch[f"{s}_shoulder_abd"] = 12.0 * up
    lean = _keys(u, knots, [0, 0, 8, 10, 22, 20, 3])
    ch["pelvis_pitch"] = 0.5 * lean
    _posture(ch, st, extra=lean)
    stride = _stride_length(leg, p["hip_amp"])
    ch["travel"] = _integral(lambda x: stride * cycles_rate * (
        1.0 - 0.55 * _smooth(x, 0.15, 0.35) - 0.45 * _smooth(x, 0.85, 1.0)), u)
    ch["heading"] = 30.0 * st["turn"] * _smooth(u, 0.25, 0.9)
    return ch


def _stairs_motion(u, st, leg, up: bool):
    """A flight of four steps: footprints, swing paths and pelvis travel along the path.

    The legs follow from the footprints by inverse kinematics (:func:`leg_ik`, in
    :func:`make_motion`, which knows the subject's bones). The feet alternate, each one
    from the step behind the other foot's to the step ahead of it, and stand flat on
    their step while the other swings, so a standing foot never rises with the body.
    """
    # the same staircase for everybody (a paired motion is the same flight of stairs)
    tread = _STAIR_TREAD
    rise = (1.0 if up else -1.0) * _STAIR_RISE
    n_steps = 4
    clearance = 0.05 * st["knee_lift"]
    duty = 0.62  # share of a two-step cycle a foot stands
    period = 1.0 / n_steps
    swing_time = 2.0 * period * (1.0 - duty)

    def step_height(k):
        return rise * np.clip(k, 0, n_steps)

    ankle = {}
    for side, first in (("r", -1), ("l", 0)):  # footprints k: along-path (k + 1/2) tread
        along = np.full(u.shape, (first + 0.5) * tread)
        height = np.full(u.shape, step_height(first))
        for i in range(n_steps):
            if (i % 2 == 0) != (side == "r"):
                continue
            start = i * period + (period - swing_time) / 2.0
            tau = np.clip((u - start) / swing_time, 0.0, 1.0)
            k_from = first + 2 * (i // 2)  # this foot's footprint before the swing
            k_to = k_from + 2
            top = max(step_height(k_from), step_height(k_to)) + clearance
            h_up = _smooth(tau, 0.0, 0.5)
            h_down = _smooth(tau, 0.5, 1.0)
            swinging = (u >= start) & (u <= start + swing_time)
            lift = np.where(tau < 0.5, step_height(k_from) + (top - step_height(k_from)) * h_up,
                            top + (step_height(k_to) - top) * h_down)
            along = np.where(swinging, (k_from + 0.5 + 2.0 * _smooth(tau, 0.0, 1.0)) * tread,
                             np.where(u > start + swing_time, (k_to + 0.5) * tread, along))
            height = np.where(swinging, lift, np.where(u > start + swing_time,
                                                       step_height(k_to), height))
        ankle[side] = np.stack([along, height], axis=1)
    c = 4.0 * np.pi * u - np.pi  # arms: each swings back while its leg swings forward
    p = _walk_params(st)
    ch = _gait(c, **{**p, "twist": 0.0})
    for side in "lr":
        for part in ("thigh", "knee", "foot"):
            ch.pop(f"{side}_{part}")
        ch[f"{side}_ankle_path"] = ankle[side]
    _posture(ch, st, extra=10.0 if up else 3.0)
    ch["travel"] = n_steps * tread * u
    ch["stairs"] = (tread, rise, n_steps)
    ch["heading"] = (25.0 if up else -25.0) * st["turn"] * _smooth(u, 0.0, 1.0)
    return ch


def _upstairs(u, st, leg):
    return _stairs_motion(u, st, leg, up=True)


def _downstairs(u, st, leg):
    return _stairs_motion(u, st, leg, up=False)


def _run_to_walk(u, st, leg):
    duration = DURATION["run_to_walk"]

    def w(x):
        return _smooth(x, 0.3, 0.7)

    def rate(x):  # gait cycles per unit phase: 1.45 Hz jogging -> 0.9 Hz walking
        return duration * (1.45 * (1.0 - w(x)) + 0.9 * w(x))

    c = _gait_angle(u, rate)
    pj, pw = _jog_params(st), _walk_params(st)
    ch = _blend(_gait(c, **pj), _gait(c, **pw), w(u))
    _posture(ch, st, extra=8.0 * (1.0 - w(u)))
    sj = 1.3 * _stride_length(leg, pj["hip_amp"])
    sw = _stride_length(leg, pw["hip_amp"])
    ch["travel"] = _integral(lambda x: rate(x) * (sj * (1 - w(x)) + sw * w(x)), u)
    ch["flight"] = (1.0 - w(u)) * 0.05 * st["bounce"] * np.clip(np.sin(2 * c - 0.4), 0, None) ** 2
    ch["heading"] = 40.0 * st["turn"] * _smooth(u, 0.0, 1.0)
    return ch


PROGRAMS = {
    "walk": _walk, "jog": _jog, "jump": _jump, "long_jump": _long_jump,
    "bend_pick_up": _bend_pick_up, "duck": _duck, "push": _push, "upstairs": _upstairs,
    "downstairs": _downstairs, "run_to_walk": _run_to_walk,
}


def leg_ik(skeleton, ch: dict, n: int, sole_offset: float = 0.0) -> None:
    """Thigh, knee and foot channels that put each foot on its path.

    ``<side>_ankle_path`` (popped): along-path position of the sole's centre and the sole's
    height above the ground, per frame; ``sole_offset``: how far the sole's centre lies
    ahead of the ankle. The pelvis is at ``travel`` along the path and as high as the legs
    comfortably reach (a smoothed lower envelope over both feet, knees slightly bent). A foot stays
    flat unless the ankle would have to bend past its range (a deep knee bend over a
    foot behind the body): then the heel lifts and the foot pivots on its toes.
    """
    rest = skeleton.rest_positions
    hip = rest[skeleton.index("l_hip")]
    knee = rest[skeleton.index("l_knee")]
    ankle = rest[skeleton.index("l_ankle")]
    toe = rest[skeleton.index("l_toe")][1:] - ankle[1:]  # (along, up) from the ankle
    thigh_len = float(np.linalg.norm(knee - hip))
    shank_len = float(np.linalg.norm(ankle - knee))
    reach = thigh_len + shank_len
    along_hip = np.broadcast_to(np.asarray(ch["travel"], dtype=float), (n,))
    paths = {s: np.asarray(ch.pop(f"{s}_ankle_path"), dtype=float) for s in "lr"}
    flat = {s: np.stack([paths[s][:, 0] - sole_offset - along_hip,
                         paths[s][:, 1] + ankle[2]], axis=1) for s in "lr"}  # ankle, flat foot
    highest = np.stack([f[:, 1] + np.sqrt(np.clip((0.97 * reach) ** 2 - f[:, 0] ** 2, 0.0,
                                                  None)) for f in flat.values()])
    # the lower envelope of both reaches, smoothed over ~5% of the motion (the body
    # rises and sinks gradually while one leg extends, not the moment the other lifts)
    span = max(1, int(round(0.05 * n)))
    lowest = minimum_filter1d(highest.min(axis=0), size=2 * span + 1, mode="nearest")
    hip_z = gaussian_filter1d(lowest, sigma=span / 2.0, mode="nearest")
    dorsiflexion = np.deg2rad(RANGE["ankle"][1] - 2.0)
    for s in "lr":
        pitch = np.zeros(n)
        for _ in range(6):  # the heel-off pitch and the leg angles, to a fixed point
            c, si = np.cos(pitch), np.sin(pitch)
            pivot = flat[s] + toe  # the toes stay where the flat foot has them
            target = pivot - np.stack([c * toe[0] - si * toe[1], si * toe[0] + c * toe[1]], 1)
            forward, drop = target[:, 0], hip_z - target[:, 1]
            r = np.clip(np.hypot(forward, drop), 1e-6, 0.999 * reach)
            bend = np.arccos(np.clip((thigh_len**2 + shank_len**2 - r**2)
                                     / (2 * thigh_len * shank_len), -1.0, 1.0))
            lean = np.arccos(np.clip((thigh_len**2 + r**2 - shank_len**2)
                                     / (2 * thigh_len * r), -1.0, 1.0))
            thigh = np.arctan2(forward, drop) + lean
            shank = thigh - (np.pi - bend)
            pitch = np.minimum(0.0, shank + dorsiflexion)
        ch[f"{s}_thigh"] = np.degrees(thigh)
        ch[f"{s}_knee"] = np.degrees(np.pi - bend)
        ch[f"{s}_foot"] = np.degrees(pitch)


def along_path(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Arc length along a planar polyline ``path`` (n, 2) of each point (..., 2): the
    nearest vertex's arc length plus the offset along its tangent (so points beyond
    either end are extrapolated)."""
    seg = np.diff(path, axis=0)
    length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))])
    tangent = np.concatenate([seg[:1], (seg[1:] + seg[:-1]) / 2.0, seg[-1:]])
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    flat = points.reshape(-1, 2)
    nearest = np.argmin(((flat[:, None] - path[None]) ** 2).sum(axis=2), axis=1)
    out = length[nearest] + np.einsum("pa,pa->p", flat - path[nearest], tangent[nearest])
    return out.reshape(points.shape[:-1])


def stair_support(along: np.ndarray, stairs: tuple) -> np.ndarray:
    """Height of the staircase ``(tread, rise, n_steps)`` at along-path positions: ground
    before the first step, then one ``rise`` per ``tread``, flat at the top."""
    tread, rise, n_steps = stairs
    return rise * np.clip(np.floor(along / tread), 0, n_steps)
