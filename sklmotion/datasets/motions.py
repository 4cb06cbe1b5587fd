"""Synthetic skeletal motions of a subject, posed by linear blend skinning.

Each motion kind is a procedural program over a *phase* ``u`` in ``[0, 1]``, the semantic
progress of the motion (the same ``u`` means the same moment of a walk for every subject).
The program gives joint-angle channels (hip/knee/ankle flexion, arm swing at shoulder and
elbow, spine bend, pelvis tilt and twist, in degrees) and a root trajectory (forward
travel, heading, flight height, floor height). The pelvis height then follows from the legs:
every frame is lifted so that the lowest sole vertex stands on the floor (plus the flight
height while airborne), which gives the vertical bob of a gait for free; and the body
is shifted horizontally so that the sole vertices touching the ground do not slide (the
programmed travel only moves it while airborne), so feet plant instead of skating.

A *style* (a dict, see :func:`make_style`) makes people move differently: stride, arm swing,
knee lift, cadence, posture lean, turn amount, crouch depth, jump height, and a monotone
time warp of the phase (``timing``), so that the frame at which a subject reaches a given
phase is not a linear resampling of another subject's.

Conventions follow :mod:`sklmotion.datasets.skeleton`: z up, the body faces +y, its left
is at -x, metres.
"""

from __future__ import annotations

import numbers
import zlib

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.interpolate import PchipInterpolator
from scipy.spatial.transform import Rotation
from sklearn.utils import check_random_state

from sklmotion.datasets.skeleton import forward_kinematics
from sklmotion.sequence import MeshSequence

__all__ = [
    "TRAINING_KINDS",
    "NOVEL_KINDS",
    "MOTION_KINDS",
    "DEFAULT_STYLE",
    "make_style",
    "subject_style",
    "make_motion",
    "motion_duration",
]

#: Motions of the training set (paired between the subjects).
TRAINING_KINDS: tuple[str, ...] = ("walk", "jog", "jump", "long_jump", "bend_pick_up")
#: Motions held out for testing the transfer on poses unlike the training ones.
NOVEL_KINDS: tuple[str, ...] = ("duck", "push", "upstairs", "downstairs", "run_to_walk")
MOTION_KINDS: tuple[str, ...] = TRAINING_KINDS + NOVEL_KINDS

# Length in seconds of each motion at cadence 1.
_DURATION = {
    "walk": 2.8, "jog": 2.4, "jump": 2.6, "long_jump": 2.8, "bend_pick_up": 3.2,
    "duck": 3.0, "push": 3.0, "upstairs": 3.0, "downstairs": 2.8, "run_to_walk": 3.4,
}

#: The neutral style. ``stride``, ``arm_swing``, ``knee_lift``, ``cadence``, ``turn``,
#: ``crouch`` and ``bounce`` are factors (1 = neutral); ``lean`` (forward posture),
#: ``elbow`` (resting elbow bend) and ``arm_rest`` (arms lowered from the A-pose) are
#: degrees; a negative ``turn`` mirrors the direction of the turns; ``timing`` holds the
#: amplitudes ``a_m`` of the phase time warp ``u(s) = s + sum_m a_m sin(pi m s)`` (``s``
#: the normalised time; monotone as long as ``sum_m pi m |a_m| < 1``).
DEFAULT_STYLE: dict = {
    "stride": 1.0,
    "arm_swing": 1.0,
    "knee_lift": 1.0,
    "cadence": 1.0,
    "lean": 4.0,
    "turn": 1.0,
    "elbow": 15.0,
    "arm_rest": 28.0,
    "crouch": 1.0,
    "bounce": 1.0,
    "timing": (0.0, 0.0, 0.0),
}

_MAX_WARP = 0.9  # bound on sum_m pi m |a_m|: the warp's slope stays >= 0.1
_FINE = np.linspace(0.0, 1.0, 2001)  # phase grid for integrating rates
#: Joint ranges (degrees) the programs are clipped to: human limits, and where linear
#: blend skinning still keeps the skin plausible (no collapse behind knee or elbow).
_RANGE = {"hip": (-45.0, 90.0), "knee": (0.0, 100.0), "ankle": (-45.0, 30.0),
          "shoulder": (-70.0, 110.0), "elbow": (0.0, 120.0)}
_SOLE_HEIGHT = 0.05  # m: rest vertices this close to the lowest one are the soles
_CONTACT = 0.012  # m: a sole vertex this close to the floor touches it


# ------------------------------------------------------------------------------ styles


def make_style(random_state: int | np.random.Generator | None = None) -> dict:
    """Draw a random personal movement style.

    Parameters
    ----------
    random_state : int, numpy Generator, RandomState or None

    Returns
    -------
    dict
        The keys of :data:`DEFAULT_STYLE`, values drawn in plausible human ranges.

    Examples
    --------
    >>> a, b = make_style(0), make_style(1)
    >>> sorted(a) == sorted(DEFAULT_STYLE), a == make_style(0), a == b
    (True, True, False)
    """
    rng = check_random_state(_as_seed(random_state))
    raw = rng.standard_normal(3) / np.arange(1, 4)
    total = rng.uniform(0.15, 0.35)
    timing = raw / (np.pi * np.sum(np.arange(1, 4) * np.abs(raw))) * total
    return {
        "stride": float(rng.uniform(0.82, 1.18)),
        "arm_swing": float(rng.uniform(0.6, 1.4)),
        "knee_lift": float(rng.uniform(0.8, 1.25)),
        "cadence": float(rng.uniform(0.85, 1.15)),
        "lean": float(rng.uniform(0.0, 10.0)),
        "turn": float(rng.uniform(0.7, 1.3)),
        "elbow": float(rng.uniform(5.0, 30.0)),
        "arm_rest": float(rng.uniform(22.0, 34.0)),
        "crouch": float(rng.uniform(0.8, 1.2)),
        "bounce": float(rng.uniform(0.8, 1.2)),
        "timing": tuple(float(a) for a in timing),
    }


def subject_style(subject) -> dict:
    """The personal style of a subject, derived deterministically from its name.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> subject_style(SimpleNamespace(name="ann")) == subject_style(SimpleNamespace(name="ann"))
    True
    """
    return make_style(zlib.crc32(str(subject.name).encode("utf-8")))


def _as_seed(random_state):
    if isinstance(random_state, np.random.Generator):
        return np.random.RandomState(random_state.integers(0, 2**31 - 1))
    return random_state


def _check_style(style: dict | None, subject) -> dict:
    base = subject_style(subject)
    if style is None:
        return base
    if not isinstance(style, dict):
        raise TypeError(f"style must be a dict or None; got {type(style).__name__}")
    unknown = sorted(set(style) - set(DEFAULT_STYLE))
    if unknown:
        raise ValueError(f"unknown style key(s) {unknown}; known: {sorted(DEFAULT_STYLE)}")
    out = {**base, **style}
    for key, value in out.items():
        if key == "timing":
            a = np.asarray(value, dtype=float).ravel()
            if not np.all(np.isfinite(a)):
                raise ValueError(f"style 'timing' must be finite numbers; got {value!r}")
            if np.pi * np.sum(np.arange(1, a.size + 1) * np.abs(a)) >= 1.0:
                raise ValueError(
                    "style 'timing' amplitudes a_m must satisfy sum_m pi*m*|a_m| < 1 so that "
                    f"the time warp stays monotone; got {tuple(a)}")
            out[key] = tuple(float(x) for x in a)
        elif not (isinstance(value, numbers.Real) and np.isfinite(value)):
            raise ValueError(f"style {key!r} must be a finite number; got {value!r}")
        elif key in ("stride", "arm_swing", "knee_lift", "cadence", "crouch",
                     "bounce") and value <= 0:
            raise ValueError(f"style {key!r} must be > 0; got {value}")
    return out


def _take_variation(style: dict, rng: np.random.RandomState) -> dict:
    """Small per-take variation of a style (nobody walks the same way twice)."""
    out = dict(style)
    for key in ("stride", "arm_swing", "knee_lift", "cadence", "turn", "crouch", "bounce"):
        out[key] = style[key] * float(np.exp(0.03 * rng.standard_normal()))
    a = np.asarray(style["timing"], dtype=float) + 0.01 * rng.standard_normal(
        len(style["timing"])) / np.arange(1, len(style["timing"]) + 1)
    slope = np.pi * np.sum(np.arange(1, a.size + 1) * np.abs(a))
    if slope > _MAX_WARP:
        a *= _MAX_WARP / slope
    out["timing"] = tuple(float(x) for x in a)
    return out


def _phase(n_frames: int, timing: tuple) -> np.ndarray:
    """Monotone time warp of the normalised frame times onto the motion phase in [0, 1]."""
    s = np.linspace(0.0, 1.0, n_frames)
    m = np.arange(1, len(timing) + 1)
    u = s + np.sin(np.pi * np.outer(s, m)) @ np.asarray(timing, dtype=float)
    u[0], u[-1] = 0.0, 1.0
    return u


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


def _stairs(x):
    """A soft staircase: flat at the integers, rising between them."""
    return x - np.sin(2.0 * np.pi * x) / (2.0 * np.pi)


def _add(ch: dict, key: str, value) -> None:
    ch[key] = ch.get(key, 0.0) + value


def _blend(a: dict, b: dict, w) -> dict:
    """Channel-wise ``(1 - w) a + w b``."""
    return {k: (1.0 - w) * a.get(k, 0.0) + w * b.get(k, 0.0) for k in set(a) | set(b)}


def _gait(c, *, hip_amp, hip_off=0.0, knee_amp, knee_stance=10.0, arm_amp, elbow,
          elbow_amp=10.0, twist=5.0, foot_amp=15.0) -> dict:
    """Joint channels of a walking/running cycle at gait angle ``c`` (left leg; right +pi).

    ``thigh`` is the thigh's forward angle from the vertical, ``foot`` the sole's pitch
    (toe up positive), both in the heading frame; ``knee``/``elbow`` are flexion.
    """
    ch = {}
    for side, shift in (("l", 0.0), ("r", np.pi)):
        cc = c + shift
        ch[f"{side}_thigh"] = hip_off + hip_amp * np.sin(cc)
        ch[f"{side}_knee"] = (3.0 + knee_stance * _bump(cc - np.pi / 2 - 0.6, 2)
                              + knee_amp * _bump(cc + 0.35, 3))
        ch[f"{side}_foot"] = foot_amp * (0.7 * _bump(cc - np.pi / 2 + 0.3, 4)
                                         - _bump(cc + np.pi / 2 + 0.25, 4))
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
                elbow_amp=12.0 * st["arm_swing"], twist=5.0 * st["stride"], foot_amp=15.0)


def _jog_params(st: dict) -> dict:
    return dict(hip_amp=29.0 * st["stride"], hip_off=8.0, knee_amp=88.0 * st["knee_lift"],
                knee_stance=25.0, arm_amp=28.0 * st["arm_swing"], elbow=75.0 + 0.5 * st["elbow"],
                elbow_amp=15.0 * st["arm_swing"], twist=7.0 * st["stride"], foot_amp=20.0)


def _gait_angle(u, cycles_rate):
    return 2.0 * np.pi * _integral(cycles_rate, u)


# ------------------------------------------------------------------------ the programs
# Each program maps the phase u (n,) to channels (degrees) and root terms: "travel" (m,
# cumulative forward distance), "heading" (degrees, positive turns left), "flight" (m) and
# "floor" (m). `leg` is the subject's leg length in metres.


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
    cycles = 2.0
    p = _walk_params(st)
    if up:
        p.update(hip_amp=12.0 * st["stride"], hip_off=22.0, knee_amp=75.0 * st["knee_lift"],
                 knee_stance=40.0)
    else:
        p.update(hip_amp=11.0 * st["stride"], hip_off=8.0, knee_amp=45.0 * st["knee_lift"],
                 knee_stance=35.0)
    c = 2 * np.pi * cycles * u
    ch = _gait(c, **p)
    _posture(ch, st, extra=10.0 if up else 3.0)
    n_steps = 2 * cycles
    ch["travel"] = 0.28 * st["stride"] * n_steps * u
    rise = 0.17 * leg / 0.86
    ch["floor"] = (1.0 if up else -1.0) * rise * _stairs(n_steps * u)
    ch["heading"] = (25.0 if up else -25.0) * st["turn"] * _smooth(u, 0.0, 1.0)
    return ch


def _upstairs(u, st, leg):
    return _stairs_motion(u, st, leg, up=True)


def _downstairs(u, st, leg):
    return _stairs_motion(u, st, leg, up=False)


def _run_to_walk(u, st, leg):
    duration = _DURATION["run_to_walk"]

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


_PROGRAMS = {
    "walk": _walk, "jog": _jog, "jump": _jump, "long_jump": _long_jump,
    "bend_pick_up": _bend_pick_up, "duck": _duck, "push": _push, "upstairs": _upstairs,
    "downstairs": _downstairs, "run_to_walk": _run_to_walk,
}


# ---------------------------------------------------------------- channels -> skeleton


def _rot(axis, degrees) -> Rotation:
    return Rotation.from_rotvec(np.outer(np.deg2rad(degrees), axis))


def _local_rotations(skeleton, ch: dict, n: int, style: dict) -> np.ndarray:
    """Per-joint local rotation matrices (n, n_joints, 3, 3) from the channels."""
    X, Y, Z = np.eye(3)

    def get(key):
        return np.broadcast_to(np.asarray(ch.get(key, 0.0), dtype=float), (n,))

    R = np.tile(np.eye(3), (n, skeleton.n_joints, 1, 1))
    pitch = get("pelvis_pitch")
    R[:, skeleton.index("pelvis")] = (_rot(Z, get("heading") + get("pelvis_yaw"))
                                      * _rot(X, -pitch)).as_matrix()
    for joint in ("spine", "chest", "neck"):
        R[:, skeleton.index(joint)] = _rot(X, -get(joint)).as_matrix()
    rest = skeleton.rest_positions
    for s, sx in (("l", -1.0), ("r", 1.0)):
        thigh, knee = get(f"{s}_thigh"), np.clip(get(f"{s}_knee"), *_RANGE["knee"])
        hip = np.clip(thigh + pitch, *_RANGE["hip"])
        ankle = np.clip(get(f"{s}_foot") - (hip - pitch - knee), *_RANGE["ankle"])
        R[:, skeleton.index(f"{s}_hip")] = (
            _rot(X, hip) * _rot(Y, -sx * get(f"{s}_hip_abd"))).as_matrix()
        R[:, skeleton.index(f"{s}_knee")] = _rot(X, -knee).as_matrix()
        R[:, skeleton.index(f"{s}_ankle")] = _rot(X, ankle).as_matrix()
        abd = get(f"{s}_shoulder_abd") - style["arm_rest"]
        R[:, skeleton.index(f"{s}_shoulder")] = (
            _rot(X, np.clip(get(f"{s}_shoulder"), *_RANGE["shoulder"]))
            * _rot(Y, -sx * abd)).as_matrix()
        upper = rest[skeleton.index(f"{s}_elbow")] - rest[skeleton.index(f"{s}_shoulder")]
        axis = np.cross(upper / np.linalg.norm(upper), Y)
        R[:, skeleton.index(f"{s}_elbow")] = _rot(
            axis / np.linalg.norm(axis), np.clip(get(f"{s}_elbow"), *_RANGE["elbow"])).as_matrix()
    return R


def _root_path(travel: np.ndarray, heading_deg: np.ndarray) -> np.ndarray:
    """Planar pelvis displacement: forward travel integrated along the heading."""
    h = np.deg2rad(heading_deg)
    step = np.diff(travel, prepend=travel[:1])
    mid = np.concatenate([h[:1], (h[1:] + h[:-1]) / 2.0])
    dx = np.cumsum(-np.sin(mid) * step)
    dy = np.cumsum(np.cos(mid) * step)
    return np.stack([dx, dy, np.zeros_like(dx)], axis=1)


def _skin(rest_vertices: np.ndarray, weights: np.ndarray, A: np.ndarray,
          t: np.ndarray) -> np.ndarray:
    """Linear blend skinning as one matrix product (same result as
    :func:`~sklmotion.datasets.skeleton.linear_blend_skinning`, ~20x faster here)."""
    n_f, n_j = A.shape[:2]
    if weights.shape != (rest_vertices.shape[0], n_j):
        raise ValueError(f"skinning weights must have shape ({rest_vertices.shape[0]}, {n_j}); "
                         f"got {weights.shape}")
    M = np.concatenate([A, t[..., None]], axis=-1)  # (f, j, 3, 4)
    blended = (weights @ M.transpose(1, 0, 2, 3).reshape(n_j, -1)).reshape(-1, n_f, 3, 4)
    out = np.einsum("vfab,vb->fva", blended[..., :3], rest_vertices, optimize=True)
    return out + blended[..., 3].transpose(1, 0, 2)


def _sole_vertices(rest_vertices: np.ndarray) -> np.ndarray:
    z = rest_vertices[:, 2]
    return np.flatnonzero(z < z.min() + _SOLE_HEIGHT)


def _foot_lock(vertices: np.ndarray, feet: list[np.ndarray], floor: np.ndarray) -> np.ndarray:
    """Horizontal root correction per frame that keeps the standing foot from sliding.

    Between consecutive frames, the vertices of the lowest foot that touch the ground
    (within ``_CONTACT`` of the floor) in both frames must not move horizontally; the
    whole body is shifted by minus their mean slip. Airborne frames keep the programmed
    travel. Returns the cumulative correction, shape (n_frames, 2).
    """
    n = len(vertices)
    heights = [vertices[:, f, 2] - floor[:, None] for f in feet]  # per foot
    correction = np.zeros((n, 2))
    for i in range(1, n):
        k = int(np.argmin([h[i].min() for h in heights]))
        touching = (heights[k][i] < _CONTACT) & (heights[k][i - 1] < _CONTACT)
        slip = np.zeros(2)
        if touching.any():
            idx = feet[k][touching]
            slip = (vertices[i, idx, :2] - vertices[i - 1, idx, :2]).mean(axis=0)
        correction[i] = correction[i - 1] - slip
    return correction


# ----------------------------------------------------------------------------- public


def motion_duration(kind: str, style: dict | None = None) -> float:
    """Default duration in seconds of a motion kind for a style (``cadence`` shortens it).

    Examples
    --------
    >>> motion_duration("walk", {"cadence": 1.0})
    2.8
    """
    kind = _check_kind(kind)
    cadence = (style or {}).get("cadence", 1.0)
    return _DURATION[kind] / float(cadence)


def _check_kind(kind) -> str:
    if not isinstance(kind, str) or kind not in _PROGRAMS:
        raise ValueError(
            f"unknown motion kind {kind!r}; training kinds: {', '.join(TRAINING_KINDS)}; "
            f"novel kinds: {', '.join(NOVEL_KINDS)}")
    return kind


def _check_subject(subject) -> None:
    for attr in ("vertices", "faces", "skeleton", "skinning_weights", "name"):
        if not hasattr(subject, attr):
            raise TypeError(f"subject must be a Subject (missing attribute {attr!r}); "
                            f"got {type(subject).__name__}")


def make_motion(
    subject,
    kind: str,
    n_frames: int | None = None,
    fps: float = 25.0,
    style: dict | None = None,
    random_state: int | np.random.Generator | None = None,
) -> MeshSequence:
    """Animate a subject: a procedural skeletal motion posed by linear blend skinning.

    Parameters
    ----------
    subject : Subject
        Rest mesh, skeleton and skinning weights (:func:`~sklmotion.datasets.body.make_subject`).
    kind : str
        One of :data:`TRAINING_KINDS` (``walk``, ``jog``, ``jump``, ``long_jump``,
        ``bend_pick_up``) or :data:`NOVEL_KINDS` (``duck``, ``push``, ``upstairs``,
        ``downstairs``, ``run_to_walk``).
    n_frames : int, optional
        Number of frames (>= 2). Default: the kind's duration for this style
        (:func:`motion_duration`, 2.4-3.4 s at cadence 1) times ``fps``.
    fps : float, default=25.0
    style : dict, optional
        Overrides of the subject's personal style (:func:`subject_style`); keys of
        :data:`DEFAULT_STYLE`.
    random_state : int, numpy Generator, RandomState or None
        Seeds a small per-take variation of the style (amplitudes, cadence, time warp).

    Returns
    -------
    MeshSequence
        ``name`` is ``"<subject>_<kind>"``. ``metadata`` holds ``"kind"``, ``"subject"``,
        ``"fps"``, ``"phase"`` (ndarray (n_frames,), strictly increasing from 0 to 1, the
        semantic progress of the motion), ``"style"`` (the style used, variation
        included), ``"root_translation"`` (n_frames, 3) pelvis displacement and
        ``"heading"`` (n_frames,) in radians (positive turns left, about +z) and
        ``"floor_height"`` (n_frames,), the height of the ground under the feet (stairs).

    Examples
    --------
    >>> from sklmotion.datasets.body import make_subject
    >>> subject = make_subject(n_vertices=900, random_state=0)
    >>> seq = make_motion(subject, "walk", n_frames=10, random_state=0)
    >>> seq.n_frames, seq.n_vertices, seq.metadata["kind"]
    (10, 900, 'walk')
    >>> float(seq.metadata["phase"][0]), float(seq.metadata["phase"][-1])
    (0.0, 1.0)
    """
    kind = _check_kind(kind)
    _check_subject(subject)
    if not (isinstance(fps, numbers.Real) and np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a finite number > 0; got {fps!r}")
    rng = check_random_state(_as_seed(random_state))
    st = _take_variation(_check_style(style, subject), rng)
    if n_frames is None:
        n_frames = max(2, int(round(motion_duration(kind, st) * fps)))
    if isinstance(n_frames, bool) or not isinstance(n_frames, numbers.Integral):
        raise TypeError(f"n_frames must be an int; got {type(n_frames).__name__}")
    if n_frames < 2:
        raise ValueError(f"n_frames must be at least 2; got {n_frames}")
    n = int(n_frames)
    u = _phase(n, st["timing"])
    skeleton = subject.skeleton
    leg = float(skeleton.proportions["leg_length"])
    ch = _PROGRAMS[kind](u, st, leg)
    R = _local_rotations(skeleton, ch, n, st)
    heading = np.broadcast_to(np.asarray(ch.get("heading", 0.0), float), (n,))
    root = _root_path(np.broadcast_to(np.asarray(ch["travel"], float), (n,)), heading)
    A, t = forward_kinematics(skeleton, R, root)
    rest = np.asarray(subject.vertices, dtype=float)
    vertices = _skin(rest, np.asarray(subject.skinning_weights, dtype=float), A, t)
    soles = _sole_vertices(rest)
    ground = rest[soles, 2].min()
    floor = np.broadcast_to(np.asarray(ch.get("floor", 0.0), float), (n,)).copy()
    lift = (floor + np.broadcast_to(np.asarray(ch.get("flight", 0.0), float), (n,))
            + ground - vertices[:, soles, 2].min(axis=1))
    vertices[:, :, 2] += lift[:, None]
    root[:, 2] = lift
    feet = [soles[rest[soles, 0] < 0], soles[rest[soles, 0] >= 0]]  # left, right
    correction = _foot_lock(vertices, feet, floor + ground)
    vertices[:, :, :2] += correction[:, None]
    root[:, :2] += correction
    metadata = {
        "kind": kind,
        "subject": subject.name,
        "fps": float(fps),
        "phase": u,
        "style": st,
        "root_translation": root,
        "heading": np.deg2rad(heading).copy(),
        "floor_height": floor,
    }
    return MeshSequence(vertices, subject.faces, fps=fps, name=f"{subject.name}_{kind}",
                        metadata=metadata)
