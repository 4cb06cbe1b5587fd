"""Synthetic skeletal motions of a subject, posed by linear blend skinning.

Each motion kind is a procedural program over a *phase* ``u`` in ``[0, 1]``, the semantic
progress of the motion (the same ``u`` means the same moment of a walk for every subject).
The program gives joint-angle channels (hip/knee/ankle flexion, arm swing at shoulder and
elbow, spine bend, pelvis tilt and twist, in degrees) and a root trajectory (forward
travel, heading, flight height, floor height). The pelvis height then follows from the legs:
every frame is lifted so that the lowest sole vertex stands on the floor (plus the flight
height while airborne), which gives the vertical bob of a gait for free; and the body
is shifted horizontally so that the sole vertices touching the ground do not slide (the
programmed travel only moves it while airborne), so feet plant instead of skating. In a
walk the thigh of a standing foot sweeps back at a steady rate and the swinging leg
retracts before it lands, so the landing foot already moves back under the body.

Stairs are a staircase in the world, one step per tread along the path: the program
places footprints on the steps and the legs reach them by inverse kinematics
(:func:`_leg_ik`); every frame is lifted so that the foot lowest above the step under it
stands on that step, so a standing foot stays flat and still while the body climbs.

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
from scipy.ndimage import gaussian_filter1d, minimum_filter1d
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
_STAIR_TREAD, _STAIR_RISE = 0.28, 0.17  # m: a standard staircase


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
    """A flight of four steps: footprints, swing paths and pelvis travel along the path.

    The legs follow from the footprints by inverse kinematics (:func:`_leg_ik`, in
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


def _foot_lock(vertices: np.ndarray, feet: list[np.ndarray],
               support: list[np.ndarray]) -> np.ndarray:
    """Horizontal root correction per frame that keeps the standing foot from sliding.

    Between consecutive frames, the vertices of the lowest foot (above the ground under
    it, ``support``: one height per foot and frame) that touch that ground (within
    ``_CONTACT``) in both frames must not move horizontally; the whole body is shifted by
    minus their mean slip. Airborne frames keep the programmed travel. Returns the
    cumulative correction, shape (n_frames, 2).
    """
    n = len(vertices)
    heights = [vertices[:, f, 2] - g[:, None] for f, g in zip(feet, support, strict=True)]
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


def _leg_ik(skeleton, ch: dict, n: int, sole_offset: float = 0.0) -> None:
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
    dorsiflexion = np.deg2rad(_RANGE["ankle"][1] - 2.0)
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


def _along_path(points: np.ndarray, path: np.ndarray) -> np.ndarray:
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


def _stair_support(along: np.ndarray, stairs: tuple) -> np.ndarray:
    """Height of the staircase ``(tread, rise, n_steps)`` at along-path positions: ground
    before the first step, then one ``rise`` per ``tread``, flat at the top."""
    tread, rise, n_steps = stairs
    return rise * np.clip(np.floor(along / tread), 0, n_steps)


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
    rest = np.asarray(subject.vertices, dtype=float)
    soles = _sole_vertices(rest)
    feet = [soles[rest[soles, 0] < 0], soles[rest[soles, 0] >= 0]]  # left, right
    if "l_ankle_path" in ch:  # footprints given: the legs follow by inverse kinematics
        ankle_y = skeleton.rest_positions[skeleton.index("l_ankle"), 1]
        _leg_ik(skeleton, ch, n, sole_offset=float(rest[soles, 1].mean() - ankle_y))
    R = _local_rotations(skeleton, ch, n, st)
    heading = np.broadcast_to(np.asarray(ch.get("heading", 0.0), float), (n,))
    root = _root_path(np.broadcast_to(np.asarray(ch["travel"], float), (n,)), heading)
    A, t = forward_kinematics(skeleton, R, root)
    vertices = _skin(rest, np.asarray(subject.skinning_weights, dtype=float), A, t)
    ground = rest[soles, 2].min()
    if "stairs" in ch:  # each foot stands on the step under its sole's centre
        path = root[:, :2] + skeleton.rest_positions[skeleton.index("pelvis"), :2]
        support = [_stair_support(_along_path(vertices[:, f, :2].mean(axis=1), path),
                                  ch["stairs"]) for f in feet]
    else:
        floor = np.broadcast_to(np.asarray(ch.get("floor", 0.0), float), (n,)).copy()
        support = [floor, floor]
    # lifted so that the foot lowest above its ground stands on it (plus any flight)
    clearance = np.min([vertices[:, f, 2].min(axis=1) - g for f, g in
                        zip(feet, support, strict=True)], axis=0)
    lift = np.broadcast_to(np.asarray(ch.get("flight", 0.0), float), (n,)) + ground - clearance
    vertices[:, :, 2] += lift[:, None]
    root[:, 2] = lift
    correction = _foot_lock(vertices, feet, [g + ground for g in support])
    vertices[:, :, :2] += correction[:, None]
    root[:, :2] += correction
    floor = np.minimum(support[0], support[1])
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
