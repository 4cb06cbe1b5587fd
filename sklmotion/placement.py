"""Where the transferred body stands in the world: gravity, floor, feet and travel.

The paper places every transferred frame by integrating regressed frame-to-frame rigid
displacements, so every regression error accumulates: the body drifts, floats or sinks,
and a still source does not give a still target. :class:`GroundedPlacement` treats the
placement as its own problem and splits it into what is absolute and what is integrated:

- **absolute, from the source's own values** (nothing accumulates):

  - *tilt* (pitch and roll relative to gravity): the swing part (:func:`swing_twist`)
    of the source root's rotation, turned by the constant ``orientation_offset_`` the
    training pairs show between the two subjects holding the same pose (their
    reference frames face differently; one leans forward more);
  - *height*: the target's lowest vertex is placed ``height_scale_`` times as high above
    its floor as the source's lowest vertex is above the source's floor (feet on the
    ground when the source stands, the scaled clearance in a jump, the scaled rise of a
    stair); with ``ground="shared"`` (both captured on the same floor, stairs and props)
    the target stands on the very ground the source stands on (:func:`support_height`)
    and only its clearance above that ground is scaled. A source hand (or any point
    but a foot) below the floor while the feet stand went through it
    (:func:`through_floor`): there the target's feet stand as high as the source's;

- **integrated, "zero in, zero out"** (a still source gives a still target):

  - *heading*: the source's heading changes times ``heading_scale_``;
  - *horizontal travel*: the displacement of the source's *root point* (its pelvis or
    its torso's centroid, whichever transfers better on the training pairs,
    ``root_point``) in its heading frame, times
    a ratio that depends on the source's speed (:meth:`GroundedPlacement.travel_ratio`),
    re-expressed in the target's heading frame;

- **ground contact**: the source's foot contacts are detected (:func:`ground_contacts`: a
  foot that does not move, from one frame to the next or, with ``contact_window``, on
  average over a short stretch, and is the lowest part of the body); while a source foot is in
  contact, the matching target foot is kept planted: the horizontal root path and a small
  turn per frame are the least-squares solution of "follow the scaled travel" plus, with
  weight ``plant_weight``, "the touching vertices of each contact foot do not move from
  one frame to the next", plus, with weight ``travel_weight``, "over each second, travel
  as far as the scaled source" (one sparse solve per sequence).

The travel ratio and heading scale are fitted on half-second steps of the training pairs
by least squares, shrunk a little towards the ratio of the two subjects' heights and
towards 1 (``prior_weight``), so that the "walks with shorter steps" style of a target
carries over while training motions that hardly travel cannot set it. Heights scale by
the height ratio (bodies and the terrain they were captured on: a stair's rise), unless
``ground="shared"``. A training pair in which either body moves faster than 10 body
heights per second between two matched frames (a cut in the capture, or a calibration
pose recorded elsewhere at its start) is fitted on its longest stretch without such a
jump, with a warning: one jumping step would otherwise weigh as dozens in the travel
fit, and a first frame elsewhere would set where transfers start. A source motion to
place with such a jump is placed stretch by stretch, each starting where the source's
does (followed through the jump, the smoothed travel and the speed-dependent ratio sent
the target metres off), with a warning too.

The up axis and floor of each subject come from its training frames
(:func:`up_axis_and_floor`) unless given.
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np
from scipy.ndimage import uniform_filter1d
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from sklmotion._ground import (
    check_up_axis,
    find_feet,
    ground_contacts,
    heading_rotation,
    horizontal_basis,
    leg_weights,
    lock_feet,
    sole_steps,
    support_height,
    swing_twist,
    through_floor,
    up_axis_and_floor,
)
from sklmotion._placement_scales import (
    group_rates,
    half_second_steps,
    heading_scale,
    jumps,
    orientation_offset,
    travel_scales,
    uncut_rows,
)
from sklmotion._planting import planted_path
from sklmotion._root_point import hip_joints, hips_path, path_mismatch, root_path, root_points
from sklmotion._validation import Interval, Options, check_params
from sklmotion._warnings import user_stacklevel

__all__ = [
    "GroundedPlacement",
    "up_axis_and_floor",
    "check_up_axis",
    "find_feet",
    "ground_contacts",
    "swing_twist",
    "support_height",
    "through_floor",
    "leg_weights",
    "lock_feet",
    "hip_joints",
]

# how much closer the hips' training paths must be (relative mismatch) for "auto" to
# follow them rather than the torso's or pelvis' (see GroundedPlacement's root_point)
_HIPS_MARGIN = 0.1
# faster than this (body heights per second; a sprinter is 6) a training pair's body did
# not move but was cut or recorded elsewhere (e.g. a calibration pose at the start)
_CUT_SPEED = 10.0


def _warn_training_cuts(cuts: list, n_left_out: int) -> None:
    """Warn about the cuts :func:`~sklmotion._placement_scales.uncut_rows` found in the
    training pairs (``(pair, row, source distance, target distance)`` each, in body
    heights)."""
    where = "; ".join(f"training pair {k}, between its matched frames {j} and {j + 1}: "
                      f"source {d_s:.2g}, target {d_t:.2g} body heights"
                      for k, j, d_s, d_t in cuts[:3])
    more = f" (and {len(cuts) - 3} more)" if len(cuts) > 3 else ""
    warnings.warn(
        f"the body jumps in one frame ({where}{more}; faster than {_CUT_SPEED:g} body "
        "heights per second): a cut in the capture or a pose recorded elsewhere, such as "
        "a calibration frame; the placement is fitted on each pair's longest stretch "
        f"without one ({n_left_out} matched frames left out)", UserWarning,
        stacklevel=user_stacklevel())


class GroundedPlacement(BaseEstimator):
    """Place transferred frames in the world from the source's own placement.

    See the module docstring for the model. Fitted by :class:`~sklmotion.MotionTransfer`
    (``placement="grounded"``), usable alone on any aligned target frames.

    Parameters
    ----------
    up_axis : None, str, int or array-like, default=None
        Up direction of both subjects' captures (see :func:`check_up_axis`); ``None``
        finds it from the training frames (:func:`up_axis_and_floor`).
    floor : float or (float, float), optional
        Floor height along the up axis (one for both subjects or ``(source, target)``);
        default: each subject's lowest training vertex.
    plant_weight : float, default=10.0
        Weight of "contact feet stay put" against "follow the scaled source travel".
    prior_weight : float, default=0.01
        Shrinkage of the fitted scales towards the height ratio and 1, as a share of the
        training steps' own weight (0: pure least squares). A taller person may well take
        shorter steps: on the synthetic set (target 10% taller, its steps 14% shorter)
        0.1 pulled the travel ratio 2-3% too high on every training motion, which over
        a few metres misplaced the body by decimetres (placed RMSE of the novel motions
        111 -> 87 mm on average with 0.01; captured pairs unchanged on average).
    speed_tol, height_tol : float, default=0.05, 0.02
        Contact detection thresholds, in source body heights (see :func:`ground_contacts`).
    contact_window : float, default=0.0
        A foot also counts as slow when its average speed over a stretch of up to this
        many seconds around a frame is below ``speed_tol`` (:func:`ground_contacts`; 0:
        from one frame to the next only). For captures registered frame by frame, whose
        whole body shifts a millimetre or two in every frame: on the synthetic set 2 mm
        of such jitter hid the contacts of 75-84% of the frames and the target's feet
        skated 0.18-0.33 m/s; with 0.2 the feet held (0.002 m/s), with 0.3 up to 4 mm.
        Off by default: on the realistic development set (clean, retargeted captures)
        0.2 doubled the contact frames of some motions, where the target's true feet
        slide while the source's stand, and raised the placed RMSE by 5% (geometric mean
        of 82 unseen motions, -10% to +39%).
    turn_weight : float, default=1.0
        How much the planting may turn the body about the up axis (larger: less).
    travel_weight, travel_span : float, default=1.0, 1.0
        Weight of "over every ``travel_span`` seconds, travel as far as the scaled
        source": planted feet alone make the body travel as far as the predicted legs
        step, and predicted steps are often too short or too long.
    travel_smoothing : float, default=0.2
        The source's travel is averaged over this many seconds before it is scaled
        (0: frame by frame).
    root_point : {"auto", "pelvis", "torso", "hips"}, default="auto"
        The point of the body whose path is followed and scaled:

        - ``"pelvis"``: the mean of the limb attachments below the root part's centre
          (near a person's hips, the root of skeleton retargeting), carried by the root
          part's vertices within about ``anchor_radius`` body heights of it, so that a
          bending spine does not move it;
        - ``"torso"``: the root part's centroid, carried by the whole root part;
        - ``"hips"``: the mean of the hip joints (``source_joints``, ``target_joints``
          of :meth:`fit`: the pivots the legs turn about), each carried by the root
          part's vertices within about ``anchor_radius`` body heights of it;
        - ``"auto"``: of ``"pelvis"`` and ``"torso"``, the one whose paths differ least
          between the two subjects on the training pairs, after one scale, turn and
          shift per pair (``root_point_mismatch_``); the hips instead when their paths
          differ clearly less, by more than 10% of the best of the other two. How a
          body's skin follows its pelvis depends on the body and its rig: on one
          captured pair the pelvis path transfers 2-5x better than the torso centroid's
          (a crouch moves the centroid), on another the centroid's does (the pelvis skin
          follows the thighs). On one captured pair (a tall slim source, a short heavy
          target) the hips' paths differ 14-27% less than the torso's, and following
          them cut the placed error by 1-39% (most on bending and sitting motions); on
          another (14% less) it changed it by -9 to +11%. On three more pairs and on
          the synthetic set the hips come within 0.1-5% of the best of the other two,
          and following them on such a near tie changed the placed error by -25 to
          +21% on captured pairs and by up to +85% on the synthetic duck walk, so there
          "auto" keeps the torso or pelvis. The hips place the start better
          (``start_point_``).
    anchor_radius : float, default=0.2
        See ``root_point="pelvis"`` and ``"hips"``.
    ground : {"scaled", "shared"}, default="scaled"
        What the ground under the source is to the target:

        - ``"scaled"``: the source's terrain scaled with the body (as a retargeted
          skeleton sees it): every height of the lowest vertex above the floor, a
          stair's rise included, times ``height_scale_``;
        - ``"shared"``: the same floor, stairs and props under both (one studio). The
          target's lowest vertex stands on the ground the source stands on (its height
          in the source's contact frames, :func:`support_height`), and only the
          clearance above that ground (a jump, a swinging foot) is scaled.

        On a synthetic staircase shared by both subjects ``"shared"`` keeps the
        standing target within 5 mm of its steps where ``"scaled"`` puts the top step
        6 cm too high (placement of true shapes). On retargeted captures whose terrain
        scales with the body, ``"scaled"`` is right: a raised platform put 1:1 under a
        smaller body placed it 5-9 cm too high.
    contact_fraction : float, default=0.01
        Soles: vertices within this many body heights of the lowest one (feet are found
        as the regions that touch the floor most often, :func:`find_feet`; a planted
        foot is held by its vertices this close to its lowest one).

    Attributes
    ----------
    source_up_, target_up_ : ndarray of shape (3,)
    source_floor_, target_floor_ : float
    source_height_, target_height_ : float
        Upright body heights (reference frames' extent along up).
    source_feet_, target_feet_ : list of ndarray
        Vertex indices of each foot, matched by order (sorted left to right).
    travel_scale_, travel_speed_slope_ : float
        Target step length per source step length: ``travel_scale_ +
        travel_speed_slope_ * speed`` (source speed in body heights per second), fitted
        on half-second steps of the training pairs (:meth:`travel_ratio`).
    heading_scale_, height_scale_ : float
    start_offset_ : ndarray of shape (3,)
        Horizontal offset of the target's start point from the source's at the start of
        the training motions, in the source's heading frame: their median (per
        coordinate), so that one take started elsewhere does not move every start.
    start_point_ : str
        The point the start is placed by (``"hips"`` when the joints are given,
        ``"pelvis"`` or ``"torso"``; not necessarily ``root_point_``): the one whose
        start offset varies least over the training pairs (median distance from
        ``start_offset_``). A new motion starts in a
        pose of its own, and the torso's centroid moves with the pose (on a captured
        pair the torso start put a sitting start 17 cm off, on another a bent-over start
        14 cm), a pelvis whose skin follows the thighs with the legs; the hip joints,
        which the legs turn about, move least.
    source_start_anchor_, target_start_anchor_ : ndarray of shape (3,)
        Each subject's start point on its reference.
    root_point_ : str
        The root point used (``root_point``, or the one ``"auto"`` chose).
    root_point_mismatch_ : dict
        With ``root_point="auto"`` and a choice: each candidate's path mismatch on the
        training pairs, in target body heights (RMS).
    source_anchor_, target_anchor_ : ndarray of shape (3,)
        Each subject's root point on its reference: the point whose path is followed.
    source_joints_, target_joints_ : list of (ndarray of int, ndarray of shape (3,))
        The hip joints (:func:`hip_joints` of ``source_joints``, ``target_joints``).
    orientation_offset_ : ndarray of shape (3, 3)
        Constant rotation from the source root's orientation (relative to its
        reference) to the target's in the same pose: the tilt of the rotation closest
        to the mean of ``Q_source.T @ Q_target`` over the training pairs, and the mean
        heading difference at their first frames. Without it a
        target whose reference frame leans otherwise than the source's is placed
        tilted by that difference in every frame (5 degrees on a captured pair).
    """

    def __init__(self, up_axis=None, floor=None, plant_weight: float = 10.0,
                 prior_weight: float = 0.01, speed_tol: float = 0.05, height_tol: float = 0.02,
                 contact_fraction: float = 0.01, turn_weight: float = 1.0,
                 travel_weight: float = 1.0, travel_span: float = 1.0,
                 anchor_radius: float = 0.2, travel_smoothing: float = 0.2,
                 root_point: str = "auto", ground: str = "scaled",
                 contact_window: float = 0.0):
        self.up_axis = up_axis
        self.floor = floor
        self.plant_weight = plant_weight
        self.prior_weight = prior_weight
        self.speed_tol = speed_tol
        self.height_tol = height_tol
        self.contact_fraction = contact_fraction
        self.turn_weight = turn_weight
        self.travel_weight = travel_weight
        self.travel_span = travel_span
        self.anchor_radius = anchor_radius
        self.travel_smoothing = travel_smoothing
        self.root_point = root_point
        self.ground = ground
        self.contact_window = contact_window

    _param_rules = {
        **{name: [Interval(numbers.Real, 0, None)]
           for name in ("plant_weight", "prior_weight", "speed_tol", "height_tol",
                        "turn_weight", "travel_weight", "travel_span", "travel_smoothing",
                        "contact_window")},
        "anchor_radius": [Interval(numbers.Real, 0, None, closed="neither")],
        "root_point": [Options("auto", "hips", "pelvis", "torso")],
        "ground": [Options("scaled", "shared")],
        "contact_fraction": [Interval(numbers.Real, 0, 1, closed="neither")],
    }

    def _check_params(self):
        check_up_axis(self.up_axis)
        check_params(self)
        floors = self.floor if isinstance(self.floor, tuple | list) else (self.floor,) * 2
        if len(floors) != 2:
            raise ValueError(f"floor must be a number or (source, target); got {self.floor!r}")
        return floors

    def fit(self, source_frames, target_frames, *, source_faces, target_faces,
            source_reference, target_reference, source_rows, target_rows, groups,
            fps: float, source_root=None, target_root=None, source_attachments=None,
            target_attachments=None, source_joints=None, target_joints=None):
        """Find up axes, floors and feet; fit the travel, heading and height scales.

        Parameters
        ----------
        source_frames, target_frames : array-like of shape (n_frames, n_vertices, 3)
            All training frames of each subject, stacked.
        source_faces, target_faces : array-like of shape (n_faces, 3)
        source_reference, target_reference : array-like of shape (n_vertices, 3)
            Each subject's upright reference shape (feet are found on it).
        source_rows, target_rows, groups : array-like of shape (n_pairs,)
            Matched training frames (rows of the stacked frames) and the training pair of
            each match, in order of source frame within each pair.
        fps : float or array-like of shape (n_training_pairs,)
            Frame rate of the source training motions (the travel is fitted over
            half-second steps): one for all, or one per training pair (``groups`` label
            the pairs ``0 .. n - 1``).
        source_root, target_root : array-like of int, optional
            Vertices of each subject's root part (the torso): its orientation is the
            body's orientation. Default: all vertices.
        source_attachments, target_attachments : list of array-like of int, optional
            Where the limbs attach to the root part (e.g. each limb's overlap band):
            the ones below the root part's centre on the reference (a person's hips)
            make the ``"pelvis"`` root point. Without them the root point is the root
            part's centroid.
        source_joints, target_joints : list of (array-like of int, array-like), optional
            Per limb attached to the root part: its vertices and its joint centre in
            reference coordinates (the pivot it turns about relative to the root part,
            e.g. as :func:`sklmotion.limbs.fit_joint_centre` finds it). The joints of the
            limbs that hold the feet (:func:`hip_joints`) make the ``"hips"`` root point.

        Returns
        -------
        self
        """
        floor_s, floor_t = self._check_params()
        Vs = np.asarray(source_frames, dtype=float)
        Vt = np.asarray(target_frames, dtype=float)
        self.source_up_, self.source_floor_ = up_axis_and_floor(Vs, self.up_axis, floor_s)
        self.target_up_, self.target_floor_ = up_axis_and_floor(Vt, self.up_axis, floor_t)
        ref_s = np.asarray(source_reference, dtype=float)
        ref_t = np.asarray(target_reference, dtype=float)
        self.source_height_ = float(np.ptp(ref_s @ self.source_up_))
        self.target_height_ = float(np.ptp(ref_t @ self.target_up_))
        feet_s = find_feet(Vs, source_faces, self.source_up_, self.contact_fraction)
        feet_t = find_feet(Vt, target_faces, self.target_up_, self.contact_fraction)
        k = min(len(feet_s), len(feet_t))  # the feet both subjects stand on most
        feet_s, feet_t = feet_s[:k], feet_t[:k]
        self.source_reference_, self.target_reference_ = ref_s, ref_t
        n_s, n_t = len(ref_s), len(ref_t)
        self.source_root_ = np.arange(n_s) if source_root is None else np.asarray(source_root)
        self.target_root_ = np.arange(n_t) if target_root is None else np.asarray(target_root)
        self.source_joints_ = hip_joints(source_joints, feet_s)
        self.target_joints_ = hip_joints(target_joints, feet_t)
        rs, rt = np.asarray(source_rows), np.asarray(target_rows)
        g = np.asarray(groups)
        rates = group_rates(fps, g)  # every pair keeps rows: the same after the cuts
        keep, cuts = uncut_rows(Vs.mean(axis=1)[rs], Vt.mean(axis=1)[rt], g, rates,
                                (self.source_height_, self.target_height_), _CUT_SPEED)
        if cuts:
            _warn_training_cuts(cuts, len(keep) - int(keep.sum()))
            rs, rt, g = rs[keep], rt[keep], g[keep]
        candidates = self._choose_root_point(Vs, Vt, rs, rt, g, source_attachments,
                                             target_attachments)
        (Q_s, Ts), (Q_t, Tt) = self._root_pose(Vs, "source"), self._root_pose(Vt, "target")

        def mean_foot(V, Q, feet):  # each foot's mean place in the body (root) frame
            c = V.mean(axis=1, keepdims=True)
            return np.stack([np.einsum("nba,nb->a", Q, V[:, f].mean(axis=1) - c[:, 0]) / len(V)
                             for f in feet])

        # order the feet across the body: over all frames the strides average out and
        # the feet's mean places differ by the stance width
        c_s, c_t = mean_foot(Vs, Q_s, feet_s), mean_foot(Vt, Q_t, feet_t)
        across = np.linalg.svd(c_s - c_s.mean(axis=0))[2][0] if len(feet_s) > 1 else np.zeros(3)
        self.source_feet_ = [feet_s[i] for i in np.argsort(c_s @ across, kind="stable")]
        self.target_feet_ = [feet_t[i] for i in np.argsort(c_t @ across, kind="stable")]

        prior = self.target_height_ / self.source_height_
        # the same pose held by both: the target's root turned by a constant from the
        # source's (the references' own orientations differ; a style's lean). Its tilt
        # holds in every matched frame; its heading only at the starts (a target that
        # turns less than the source drifts apart in heading during a motion)
        first = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
        self.orientation_offset_ = orientation_offset(Q_s[rs], Q_t[rt], first,
                                                      self.target_up_)
        # the source's heading as the target's would be (offset included): source travel
        # in this frame, re-expressed in the target's, keeps its world direction
        yaw_s = swing_twist(np.matmul(Q_s, self.orientation_offset_), self.source_up_)[0]
        yaw_t = swing_twist(Q_t, self.target_up_)[0]

        def local(yaw, up, a, vec):  # horizontal part of vec in the heading frame at a
            d = np.einsum("nba,nb->na", heading_rotation(yaw[a], up), vec)
            return d - np.outer(d @ up, up)

        # where the target starts relative to the source (first match of each pair), at
        # the point whose offset the training starts agree on best: the torso's
        # centroid moves with the pose (a crouch, a lean), a pelvis whose skin follows
        # the thighs with the legs, and a new motion starts in a pose of its own
        spread, offsets = {}, {}
        for point, (anchor_s, anchor_t) in candidates.items():
            start_s = self._root_path(Vs[rs[first]], "source", point, anchor_s)[1]
            start_t = self._root_path(Vt[rt[first]], "target", point, anchor_t)[1]
            each = local(yaw_s, self.source_up_, rs[first], start_t - start_s)
            # median and median distance: one take started elsewhere (after a cut, or
            # where the builder of a retargeted pair scales positions about its origin)
            # does not move every transfer's start
            offsets[point] = np.median(each, axis=0)
            spread[point] = float(np.median(np.linalg.norm(each - offsets[point], axis=1)))
        self.start_point_ = min(spread, key=spread.get)
        self.source_start_anchor_, self.target_start_anchor_ = candidates[self.start_point_]
        self.start_offset_ = offsets[self.start_point_]
        # scales from the lengths of the paths over half-second steps: per frame, the
        # correspondence's stalls (a target frame repeated) and the subjects' different
        # sway would dominate
        a, b, rate = half_second_steps(g, rates)
        ds = local(yaw_s, self.source_up_, rs[a], Ts[rs[b]] - Ts[rs[a]])
        dt = local(yaw_t, self.target_up_, rt[a], Tt[rt[b]] - Tt[rt[a]])
        ls = np.linalg.norm(ds, axis=1)  # source step lengths
        speed = ls * rate / (b - a) / self.source_height_
        self.travel_scale_, self.travel_speed_slope_ = travel_scales(
            ls, np.linalg.norm(dt, axis=1), speed, prior, self.prior_weight)
        self.heading_scale_ = heading_scale(yaw_s[rs[a]], yaw_s[rs[b]], yaw_t[rt[a]],
                                            yaw_t[rt[b]], self.prior_weight)
        self.height_scale_ = prior
        return self

    # ------------------------------------------------------------------ placing
    def source_contacts(self, frames, fps: float) -> np.ndarray:
        """:func:`ground_contacts` of source frames ``(n_frames, n_vertices, 3)``."""
        check_is_fitted(self, "source_feet_")
        return ground_contacts(frames, self.source_feet_, self.source_up_, self.source_floor_,
                               fps, self.speed_tol, self.height_tol, self.source_height_,
                               window=getattr(self, "contact_window", 0.0))

    def travel_ratio(self, speed) -> np.ndarray:
        """Target step length per source step length at a source speed (body heights
        per second): ``travel_scale_ + travel_speed_slope_ * speed``, kept within a
        quarter and four times the height ratio (no wild extrapolation)."""
        check_is_fitted(self, "travel_scale_")
        prior = self.target_height_ / self.source_height_
        ratio = self.travel_scale_ + self.travel_speed_slope_ * np.asarray(speed, dtype=float)
        return np.clip(ratio, prior / 4, 4 * prior)

    def _choose_root_point(self, Vs, Vt, rs, rt, groups, source_attachments,
                           target_attachments):
        """Set ``root_point_`` and the two anchors (see ``root_point``); return every
        candidate point both subjects have, name -> (source anchor, target anchor)."""
        cand_s = root_points(self.source_reference_, self.source_root_, source_attachments,
                             self.source_up_, self.source_joints_)
        cand_t = root_points(self.target_reference_, self.target_root_, target_attachments,
                             self.target_up_, self.target_joints_)
        names = [n for n in cand_s if n in cand_t]
        if self.root_point == "hips" and "hips" not in names:
            raise ValueError("root_point='hips' needs the joints of the limbs that hold the "
                             "feet (source_joints and target_joints: the hips) on both "
                             f"subjects; these subjects allow {names}")
        if self.root_point != "auto" and self.root_point not in names:
            raise ValueError(f"root_point={self.root_point!r} needs limbs attached below the "
                             f"root part's centre on both subjects (the hips); these "
                             f"subjects allow {names}")
        self.root_point_mismatch_ = {}
        if self.root_point == "auto" and len(names) > 1:
            basis_s = horizontal_basis(self.source_up_)
            basis_t = horizontal_basis(self.target_up_)
            for name in names:
                Ps = self._root_path(Vs[rs], "source", name, cand_s[name])[1] @ basis_s.T
                Pt = self._root_path(Vt[rt], "target", name, cand_t[name])[1] @ basis_t.T
                self.root_point_mismatch_[name] = path_mismatch(
                    Ps, Pt, groups) / self.target_height_
            mismatch = self.root_point_mismatch_
            others = {n: m for n, m in mismatch.items() if n != "hips"}
            name = min(others, key=others.get)
            # the hips only when their paths agree clearly better: near a tie the
            # choice is noise, and following the hips then cost up to +85% (root_point)
            if "hips" in mismatch and mismatch["hips"] < (1 - _HIPS_MARGIN) * others[name]:
                name = "hips"
        else:
            name = names[0] if self.root_point == "auto" else self.root_point  # the torso
        self.root_point_ = name
        self.source_anchor_, self.target_anchor_ = cand_s[name], cand_t[name]
        return {n: (cand_s[n], cand_t[n]) for n in names}

    def _root_path(self, frames, who: str, point: str, anchor):
        """:func:`~sklmotion._root_point.root_path` (or ``hips_path``) of ``frames`` for
        root point ``point`` at ``anchor``."""
        root = getattr(self, f"{who}_root_")
        radius = None if point == "torso" else \
            self.anchor_radius * getattr(self, f"{who}_height_")
        frames = np.asarray(frames, dtype=float)
        if point == "hips":
            return hips_path(getattr(self, f"{who}_reference_"), frames, root,
                             getattr(self, f"{who}_joints_"), radius)
        return root_path(getattr(self, f"{who}_reference_")[root], frames[:, root], anchor,
                         radius)

    def _start_points(self, frames, who: str) -> np.ndarray:
        """Where the start point (``start_point_``) of each frame is."""
        point = getattr(self, "start_point_", None)
        if point is None:  # a model saved before the start point: the root point
            return self._root_pose(frames, who)[1]
        return self._root_path(frames, who, point, getattr(self, f"{who}_start_anchor_"))[1]

    def _root_pose(self, frames, who: str) -> tuple[np.ndarray, np.ndarray]:
        """Rotation of the root part of each frame relative to the subject's reference,
        and where its root point is (a pelvis carried by the root part's vertices near
        it, so a bending spine does not move it)."""
        return self._root_path(frames, who, self.root_point_, getattr(self, f"{who}_anchor_"))

    def place(self, source_frames, aligned, fps: float, initial_rotation=None,
              initial_translation=None):
        """Rigid placement of each aligned target frame, following one source sequence.

        Parameters
        ----------
        source_frames : array-like of shape (n_frames, n_source_vertices, 3)
            The source motion.
        aligned : array-like of shape (n_frames, n_target_vertices, 3)
            The transferred target shapes in the target's reference frame. Their root
            parts are turned to the source root's orientation (heading scaled).
        fps : float
        initial_rotation : array-like of shape (3, 3), optional
            Its heading sets the first frame's heading (default: the source's); the tilt
            always comes from the source frame.
        initial_translation : array-like of shape (3,), optional
            Its horizontal part sets the first frame's root point (default: the
            source's first root point shifted by ``start_offset_``); the height always comes from
            the floor rule.

        Returns
        -------
        R : ndarray of shape (n_frames, 3, 3)
        T : ndarray of shape (n_frames, 3)
            Placed frame ``i`` is ``aligned[i] @ R[i].T + T[i]``.
        contacts : ndarray of bool of shape (n_frames, n_feet)
            The source contacts the target feet were planted on.
        """
        check_is_fitted(self, "source_feet_")
        Vs = np.asarray(source_frames, dtype=float)
        A = np.asarray(aligned, dtype=float)
        n = len(A)
        if len(Vs) != n:
            raise ValueError(f"source_frames ({len(Vs)}) and aligned ({n}) must have one "
                             "entry per frame")
        cuts, moved = jumps(Vs.mean(axis=1), fps, self.source_height_, _CUT_SPEED)
        if not len(cuts):
            return self._place_stretch(Vs, A, fps, initial_rotation, initial_translation)
        shown = ", ".join(f"{j} and {j + 1} ({moved[j]:.2g} body heights)" for j in cuts[:3])
        warnings.warn(
            f"the source body jumps in one frame, between frames {shown}"
            f"{' and more' if len(cuts) > 3 else ''} (faster than {_CUT_SPEED:g} body "
            "heights per second): a cut or a pose recorded elsewhere; each stretch between "
            "jumps is placed as a motion of its own, starting where the source's does",
            UserWarning, stacklevel=user_stacklevel())
        bounds = np.r_[0, cuts + 1, n]
        pieces = [self._place_stretch(Vs[a:b], A[a:b], fps,
                                      initial_rotation if a == 0 else None,
                                      initial_translation if a == 0 else None)
                  for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        return tuple(np.concatenate(parts) for parts in zip(*pieces, strict=True))

    def _place_stretch(self, Vs, A, fps, initial_rotation, initial_translation):
        """:meth:`place` of a source motion without jumps."""
        Q_s, Ts = self._root_pose(Vs, "source")
        up_s, up_t = self.source_up_, self.target_up_
        Q_p = np.matmul(Q_s, self.orientation_offset_)  # the target's root, as held
        yaw_s = swing_twist(Q_p, up_s)[0]
        yaw_p, swing = swing_twist(Q_p, up_t)
        turn = np.unwrap(yaw_p) - np.unwrap(yaw_p)[0]
        yaw0 = yaw_p[0] if initial_rotation is None else swing_twist(
            np.asarray(initial_rotation, dtype=float)[None], up_t)[0][0]
        yaw_t = yaw0 + self.heading_scale_ * turn
        H_t = heading_rotation(yaw_t, up_t)
        # turn each aligned frame so that its root has the wanted world orientation
        Q_a, anchor = self._root_pose(A, "target")
        R = np.matmul(np.matmul(H_t, swing), Q_a.transpose(0, 2, 1))
        W = np.matmul(A, R.transpose(0, 2, 1))  # rotated, not yet translated
        centre = np.einsum("nab,nb->na", R, anchor)  # the root point, rotated
        W -= centre[:, None]  # placed root point = T + centre

        # height: the lowest vertex as high above the floor as the source's, scaled (with
        # ground="shared" only its clearance above the ground the source stands on); where
        # a source hand goes through the floor its feet are what stands: the target's
        # lowest foot point instead stands as high as the source's
        contacts = self.source_contacts(Vs, fps)
        h_s, h_t = Vs @ up_s, W @ up_t
        lift = h_s.min(axis=1) - self.source_floor_
        low_t = h_t.min(axis=1)
        if self.source_feet_ and self.target_feet_:
            foot_lift = np.min([h_s[:, f].min(axis=1) for f in self.source_feet_],
                               axis=0) - self.source_floor_
            stand = np.minimum(foot_lift, 0.0)  # where the feet bear on the floor
            through = through_floor(lift, stand, self.height_tol * self.source_height_)
            lift = lift + through * (stand - lift)
            low_feet = np.min([h_t[:, f].min(axis=1) for f in self.target_feet_], axis=0)
            low_t = low_t + through * (low_feet - low_t)
        ground = np.zeros(len(A)) if getattr(self, "ground", "scaled") == "scaled" else \
            support_height(lift, contacts.any(axis=1))
        height = self.target_floor_ + ground + self.height_scale_ * (lift - ground) - low_t

        # horizontal: scaled source travel, contact feet planted
        H_s = heading_rotation(yaw_s, up_s)
        d = np.einsum("nba,nb->na", H_s[:-1], np.diff(Ts, axis=0))
        d -= np.outer(d @ up_s, up_s)
        # smoothed a little: the sway within a step is the target's own (its planted
        # feet decide it); smoothed over a whole step (0.5 s), the prior loses the
        # speed-up of a push-off that the frames between two detected contacts need
        # the ratio's speed over half-second steps, as it was fitted
        step = uniform_filter1d(d, size=max(1, int(round(fps / 2))), axis=0, mode="nearest")
        d = uniform_filter1d(d, size=max(1, int(round(fps * self.travel_smoothing))), axis=0,
                             mode="nearest")
        velocity = np.einsum("nab,nb->na", H_t[:-1], d) * self.travel_ratio(
            np.linalg.norm(step, axis=1) * fps / self.source_height_)[:, None]
        if initial_translation is None:  # the start points placed apart by the offset
            start_t = R[0] @ self._start_points(A[:1], "target")[0] - centre[0]
            start = self._start_points(Vs[:1], "source")[0] + H_t[0] @ self.start_offset_ \
                - start_t
        else:
            start = np.asarray(initial_translation, dtype=float)
        soles = [sole_steps(W[:, f], up_t, self.contact_fraction * self.target_height_)
                 for f in self.target_feet_]
        cur = np.stack([c for c, _ in soles], axis=1)
        prev = np.stack([p for _, p in soles], axis=1)
        basis = horizontal_basis(up_t)
        horizontal, turn = planted_path(
            start @ basis.T, velocity @ basis.T, cur @ basis.T, prev @ basis.T, contacts,
            lever=0.1 * self.target_height_, fps=fps, plant_weight=self.plant_weight,
            travel_weight=self.travel_weight, travel_span=self.travel_span,
            turn_weight=self.turn_weight)
        correction = heading_rotation(turn, up_t)
        R = np.matmul(correction, R)
        centre = np.einsum("nab,nb->na", correction, centre)
        T = horizontal @ basis + height[:, None] * up_t - centre
        return R, T, contacts
