"""Synthetic motions: every kind runs, moves and turns, skins plausibly, styles differ."""

import numpy as np
import pytest

from sklmotion.datasets.body import make_subject_pair
from sklmotion.datasets.motions import (
    DEFAULT_STYLE,
    MOTION_KINDS,
    NOVEL_KINDS,
    TRAINING_KINDS,
    _skin,
    make_motion,
    make_style,
    motion_duration,
    subject_style,
)
from sklmotion.datasets.skeleton import linear_blend_skinning
from sklmotion.datasets.transfer import SOURCE_STYLE, TARGET_STYLE
from sklmotion.procrustes import rigid_align
from sklmotion.segmentation import mesh_edges

# Stated bounds for linear blend skinning over whole motions (both default subjects, every
# kind): no edge collapses to a point or tears, 99.9 % of all edge lengths stay within
# EDGE_BULK of their rest length (the rest are the front hip crease at ~90 degrees of
# flexion, which folds), and the enclosed volume stays within VOLUME of the rest volume
# (no candy-wrapper collapse of a limb).
EDGE_ALL = (0.05, 3.0)
EDGE_BULK = (0.35, 2.0)
VOLUME = (0.9, 1.02)


@pytest.fixture(scope="module")
def pair():
    return make_subject_pair(random_state=0)


@pytest.fixture(scope="module")
def motions(pair):
    """Every kind for both subjects in the dataset's styles and frame rates."""
    src, tgt = pair
    out = {}
    for kind in MOTION_KINDS:
        out["source", kind] = make_motion(src, kind, fps=25, style=SOURCE_STYLE, random_state=1)
        out["target", kind] = make_motion(tgt, kind, fps=50, style=TARGET_STYLE, random_state=2)
    return out


def _volume(vertices, faces):
    t = vertices[..., faces, :]
    return np.einsum("...i,...i->...", t[..., 0, :], np.cross(t[..., 1, :], t[..., 2, :])
                     ).sum(-1) / 6.0


def _yaw(R):
    return np.degrees(np.arctan2(R[1, 0], R[0, 0]))


def test_kinds_are_the_papers():
    assert TRAINING_KINDS == ("walk", "jog", "jump", "long_jump", "bend_pick_up")
    assert NOVEL_KINDS == ("duck", "push", "upstairs", "downstairs", "run_to_walk")


@pytest.mark.parametrize("kind", MOTION_KINDS)
@pytest.mark.parametrize("who", ["source", "target"])
def test_every_kind_runs_with_metadata(motions, pair, kind, who):
    seq = motions[who, kind]
    subject = pair[0] if who == "source" else pair[1]
    assert seq.vertices.shape == (seq.n_frames, subject.n_vertices, 3)
    assert np.array_equal(seq.faces, subject.faces)
    assert np.all(np.isfinite(seq.vertices))
    assert 2.0 <= seq.duration <= 4.0
    md = seq.metadata
    assert md["kind"] == kind and md["subject"] == subject.name
    assert md["fps"] == seq.fps == (25.0 if who == "source" else 50.0)
    phase = md["phase"]
    assert phase.shape == (seq.n_frames,) and phase[0] == 0.0 and phase[-1] == 1.0
    assert np.all(np.diff(phase) > 0)
    assert md["root_translation"].shape == (seq.n_frames, 3)
    # The body never sinks into the ground under it.
    assert np.all(seq.vertices[:, :, 2].min(axis=1) >= md["floor_height"] - 0.01)


@pytest.mark.parametrize("kind", MOTION_KINDS)
@pytest.mark.parametrize("who", ["source", "target"])
def test_every_motion_moves_and_turns(motions, pair, kind, who):
    seq = motions[who, kind]
    subject = pair[0] if who == "source" else pair[1]
    torso = subject.segmentation.parts["torso"]
    first, last = seq.vertices[0, torso], seq.vertices[-1, torso]
    travel = np.linalg.norm(last[:, :2].mean(0) - first[:, :2].mean(0))
    assert travel > 0.3, f"{kind}: the body travels only {travel:.2f} m"
    R, _ = rigid_align(first, last)
    turned = _yaw(R)
    expected = np.degrees(seq.metadata["heading"][-1] - seq.metadata["heading"][0])
    assert abs(expected) >= 15.0
    assert abs(turned - expected) < 12.0, (kind, turned, expected)


def test_jumps_fly_and_stairs_climb(motions):
    for kind in ("jump", "long_jump"):
        lowest = motions["source", kind].vertices[:, :, 2].min(axis=1)
        assert lowest.max() > 0.15, f"{kind}: feet never leave the ground"
    walk = motions["source", "walk"].vertices[:, :, 2].min(axis=1)
    assert walk.max() < 0.02  # a walk keeps one foot on the floor
    up = motions["target", "upstairs"].vertices[:, :, 2].min(axis=1)
    down = motions["target", "downstairs"].vertices[:, :, 2].min(axis=1)
    assert up[-1] - up[0] > 0.5 and down[0] - down[-1] > 0.5


@pytest.mark.parametrize("who", ["source", "target"])
def test_skinning_keeps_edges_and_volume_plausible(motions, pair, who):
    subject = pair[0] if who == "source" else pair[1]
    edges = mesh_edges(subject.faces)[0]
    rest = np.linalg.norm(subject.vertices[edges[:, 0]] - subject.vertices[edges[:, 1]], axis=1)
    rest_volume = _volume(subject.vertices, subject.faces)
    for kind in MOTION_KINDS:
        seq = motions[who, kind]
        v = seq.vertices[:: int(round(seq.fps / 25))]  # every pose at 25 fps is enough
        ratio = np.linalg.norm(v[:, edges[:, 0]] - v[:, edges[:, 1]], axis=2) / rest
        assert EDGE_ALL[0] <= ratio.min() and ratio.max() <= EDGE_ALL[1], kind
        lo, hi = np.quantile(ratio, [0.001, 0.999])
        assert EDGE_BULK[0] <= lo and hi <= EDGE_BULK[1], (kind, lo, hi)
        vol = _volume(v, subject.faces) / rest_volume
        assert VOLUME[0] <= vol.min() and vol.max() <= VOLUME[1], (kind, vol.min(), vol.max())


def test_fast_skinning_matches_reference(pair):
    src = pair[0]
    rng = np.random.default_rng(0)
    A = rng.normal(size=(3, src.skeleton.n_joints, 3, 3))
    t = rng.normal(size=(3, src.skeleton.n_joints, 3))
    np.testing.assert_allclose(_skin(src.vertices, src.skinning_weights, A, t),
                               linear_blend_skinning(src.vertices, src.skinning_weights, A, t),
                               atol=1e-12)


def test_deterministic_under_random_state(pair):
    src = pair[0]
    a = make_motion(src, "jog", n_frames=12, random_state=5)
    b = make_motion(src, "jog", n_frames=12, random_state=5)
    c = make_motion(src, "jog", n_frames=12, random_state=6)
    assert np.array_equal(a.vertices, b.vertices)
    assert np.array_equal(a.metadata["phase"], b.metadata["phase"])
    assert not np.allclose(a.vertices, c.vertices)


def _feet(subject):
    names = subject.skeleton.names
    top = np.argmax(subject.skinning_weights, axis=1)
    return [np.flatnonzero(np.isin(top, [names.index(f"{s}_ankle"), names.index(f"{s}_toe")]))
            for s in "lr"]


def _gait_measures(seq, subject):
    """(steps per second, distance per step / leg length) measured on the mesh: a step is a
    change of the foot that is lowest."""
    feet = _feet(subject)
    lowest = np.argmin([seq.vertices[:, f, 2].min(axis=1) for f in feet], axis=0)
    switches = np.flatnonzero(np.diff(lowest) != 0)
    steps = len(switches) - 1
    centre = seq.vertices[:, :, :2].mean(axis=1)
    path = np.linalg.norm(np.diff(centre[switches[0]:switches[-1] + 1], axis=0), axis=1).sum()
    seconds = (switches[-1] - switches[0]) / seq.fps
    return steps / seconds, path / steps / subject.skeleton.proportions["leg_length"]


def test_styles_make_the_same_body_move_differently(pair):
    src = pair[0]
    a = make_motion(src, "walk", style=SOURCE_STYLE, random_state=0)
    b = make_motion(src, "walk", style=TARGET_STYLE, random_state=0)
    cad_a, stride_a = _gait_measures(a, src)
    cad_b, stride_b = _gait_measures(b, src)
    assert cad_a > 1.05 * cad_b  # the source style steps faster
    assert stride_a > 1.1 * stride_b  # and takes longer strides (relative to its legs)
    # The time warp is part of the style: the phase is not a linear function of time.
    s = np.linspace(0, 1, a.n_frames)
    assert np.abs(a.metadata["phase"] - s).max() > 0.01
    b_same = make_motion(src, "walk", n_frames=a.n_frames, style=TARGET_STYLE, random_state=0)
    assert np.abs(a.metadata["phase"] - b_same.metadata["phase"]).max() > 0.01


def test_the_two_default_subjects_move_differently(motions, pair):
    src, tgt = pair
    cad_s, stride_s = _gait_measures(motions["source", "walk"], src)
    cad_t, stride_t = _gait_measures(motions["target", "walk"], tgt)
    assert abs(cad_s - cad_t) > 0.05 * cad_t
    assert abs(stride_s - stride_t) > 0.1 * stride_t


def test_subject_style_default_differs_by_person(pair):
    src, tgt = pair
    assert subject_style(src) != subject_style(tgt)
    assert set(make_style(0)) == set(DEFAULT_STYLE)
    # Without a style the personal style is used.
    a = make_motion(src, "walk", n_frames=8, random_state=0)
    b = make_motion(src, "walk", n_frames=8, style=subject_style(src), random_state=0)
    assert np.array_equal(a.vertices, b.vertices)


def test_default_length_follows_kind_and_cadence(pair):
    src = pair[0]
    seq = make_motion(src, "walk", fps=50, style={"cadence": 1.0, "timing": (0.0,)},
                      random_state=0)
    used = seq.metadata["style"]  # the take's style: cadence varied by a few percent
    assert seq.n_frames == round(50 * motion_duration("walk", used))
    assert abs(used["cadence"] - 1.0) < 0.15
    assert make_motion(src, "duck", n_frames=7, random_state=0).n_frames == 7


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"kind": "moonwalk"}, "unknown motion kind 'moonwalk'.*walk, jog"),
        ({"kind": "walk", "fps": 0}, "fps must be"),
        ({"kind": "walk", "fps": float("nan")}, "fps must be"),
        ({"kind": "walk", "n_frames": 1}, "at least 2"),
        ({"kind": "walk", "style": {"swagger": 2}}, "unknown style key"),
        ({"kind": "walk", "style": {"stride": -1}}, "'stride' must be > 0"),
        ({"kind": "walk", "style": {"timing": (0.5,)}}, "monotone"),
    ],
)
def test_bad_arguments_raise_clear_errors(pair, kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_motion(pair[0], **kwargs)


def test_bad_types_raise(pair):
    with pytest.raises(TypeError, match="n_frames must be an int"):
        make_motion(pair[0], "walk", n_frames=2.5)
    with pytest.raises(TypeError, match="subject must be a Subject"):
        make_motion(np.zeros((3, 3)), "walk")


def _sole_feet(rest):
    """Left and right sole vertices of a rest mesh (within 5 cm of its lowest vertex)."""
    soles = np.flatnonzero(rest[:, 2] < rest[:, 2].min() + 0.05)
    return [soles[rest[soles, 0] < 0], soles[rest[soles, 0] >= 0]]


@pytest.mark.parametrize("kind", ["walk", "jog", "bend_pick_up"])
def test_standing_foot_does_not_slide(motions, pair, kind):
    seq = motions["source", kind]
    rest = pair[0].vertices
    feet = _sole_feet(rest)
    v = seq.vertices
    height = v[:, :, 2] - seq.metadata["floor_height"][:, None] - rest[:, 2].min()
    slips = []
    for i in range(1, seq.n_frames):
        lowest = min(feet, key=lambda f: height[i, f].min())
        touch = lowest[(height[i, lowest] < 0.012) & (height[i - 1, lowest] < 0.012)]
        if len(touch):
            slips.append(np.linalg.norm((v[i, touch, :2] - v[i - 1, touch, :2]).mean(0)))
    assert len(slips) > seq.n_frames // 3  # on the ground most of the time
    assert max(slips) < 1e-9


@pytest.mark.parametrize("kind", ["walk", "duck", "run_to_walk", "upstairs", "downstairs"])
@pytest.mark.parametrize("who", ["source", "target"])
def test_walking_never_pulls_the_body_backwards(motions, kind, who):
    # The foot that lands must already move back under the body: a foot landing while it
    # still swings forward, then locked, dragged the pelvis back at 2-3 m/s at every step.
    seq = motions[who, kind]
    root, heading = seq.metadata["root_translation"], seq.metadata["heading"]
    step = np.diff(root[:, :2], axis=0) * seq.fps
    forward = np.stack([-np.sin(heading[1:]), np.cos(heading[1:])], axis=1)
    speed = np.einsum("fa,fa->f", step, forward)
    assert np.mean(speed < 0) < 0.1, (kind, np.mean(speed < 0))  # was 20-25% on walks
    assert speed.min() > -1.0, (kind, speed.min())


@pytest.mark.parametrize("kind", ["upstairs", "downstairs"])
@pytest.mark.parametrize("who", ["source", "target"])
def test_a_foot_on_a_stair_stands_still(motions, pair, kind, who):
    seq = motions[who, kind]
    subject = pair[0] if who == "source" else pair[1]
    rest = subject.vertices
    feet = _sole_feet(rest)
    rise = 0.17  # the one staircase of the stair motions
    v = seq.vertices
    standing, levels = np.zeros(seq.n_frames - 1, bool), []
    for f in feet:
        low = v[:, f, 2].min(axis=1) - rest[:, 2].min()
        on_step = np.abs(low - rise * np.round(low / rise)) < 0.003
        lowest = np.argsort(v[:, f, 2], axis=1)[:, :5]
        moved = np.linalg.norm(np.take_along_axis(v[1:, f], lowest[1:, :, None], 1)
                               - np.take_along_axis(v[:-1, f], lowest[1:, :, None], 1), axis=2)
        still = on_step[1:] & on_step[:-1] & (moved.max(axis=1) * seq.fps < 0.05)
        standing |= still
        levels.extend(np.round(low[1:][still] / rise).astype(int).tolist())
    # a foot stands still on a step most of the time (the feet used to ride up a ramp of
    # the motion's phase with the body, 25 cm/s, as on an escalator, on 29% of frames) ...
    assert standing.mean() > 0.7
    # ... on the ground, then on one step after another, one rise apart
    sign = 1 if kind == "upstairs" else -1
    assert set(levels) >= {0, sign, 2 * sign, 3 * sign}
