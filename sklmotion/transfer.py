"""The façade: train a source -> target motion transfer and apply it to new motions.

:class:`MotionTransfer` chains the stages of the method (paper secs. 4-6) for users
who have mesh sequences rather than feature arrays:

1. per subject, :class:`~sklmotion.rigid.RigidDisplacementEncoder` then
   :class:`~sklmotion.parts.BodyPartPCA` on all its training frames;
2. :class:`~sklmotion.densify.DTWDensifier` turns the keyposes of each training pair into
   one target frame per source frame;
3. :class:`~sklmotion.regression.MotionTransferRegressor` fits one Gaussian process per
   feature block (rigid displacement, each body part);
4. :class:`~sklmotion.reconstruct.MeshReconstructor` corrects, stitches and places the
   predicted parts into the target subject's mesh.

Every piece stays reachable as a fitted attribute, so the sklearn-level tools
(``cross_validate``, ``GridSearchCV``...) can be used on ``dense_.X`` / ``dense_.Y``.
"""

from __future__ import annotations

import copy
import numbers
from collections.abc import Mapping, Sequence

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.frozen import FrozenEstimator
from sklearn.utils.validation import check_is_fitted

from sklmotion._transfer_checks import (
    check_frame_map,
    check_source_motion,
    check_training_input,
    unpack_pairs,
)
from sklmotion._transfer_limbs import (
    fit_transfer_band_weights,
    held_out_fit,
    held_out_rows,
    limb_placements,
)
from sklmotion._transfer_placement import fit_world_placement, placed_target, target_leg_weights
from sklmotion._transfer_training import (
    fit_densifier,
    fit_subject_encoders,
    training_mirrors,
    training_targets,
)
from sklmotion._uncertainty import fit_std_calibration, readable_std
from sklmotion._units import (
    PERSON_HEIGHT,
    scaled_sequence,
    sequence_height,
    unit_scale_for,
)
from sklmotion._validation import Bool, InstanceOf, Interval, Options, check_params
from sklmotion.fingerprint import mesh_fingerprint
from sklmotion.limbs import placement_inputs
from sklmotion.mirror import mirror_sequence
from sklmotion.placement import GroundedPlacement
from sklmotion.reconstruct.reconstructor import MeshReconstructor
from sklmotion.regression import MotionTransferRegressor
from sklmotion.segmentation import Segmentation
from sklmotion.sequence import MeshSequence
from sklmotion.subsampling import subsample_by_time

__all__ = ["MotionTransfer", "unit_scale_for", "PERSON_HEIGHT"]

N_RIGID = 6
# Private modules hold the input checks (_transfer_checks), the captures' units (_units),
# the subjects' encoding and the regressor's targets (_transfer_training), the world
# placement and foot lock (_transfer_placement) and the limb placements' band weights and
# prediction (_transfer_limbs); this module holds the estimator.


class MotionTransfer(BaseEstimator):
    """Transfer captured surface motion from a source subject to a target subject.

    A default chosen by measurement says why; the measurements are in the section named
    in brackets of the measured results behind default choices (``asv_bench/RESULTS.md``).

    Parameters
    ----------
    n_components : int or dict, default=40
        PCA coefficients per body part (both subjects); see :class:`~sklmotion.parts.BodyPartPCA`.
        Why 40, not the paper's 20: on 82 unseen motions of a realistic development
        set (MakeHuman bodies posed by real motion capture, both directions) it cut the
        shape RMSE by 5.4% (geometric mean; better on 68, worse by more than 10% on two
        arm-folding motions) and the placed RMSE by 2.6%, at the same fit and transfer
        speed; 30 gave 3.4%, 60 6.1%. On the synthetic demo it is within 1 mm (push
        24.5 -> 25.5 mm). Capped, with a warning, at the training frames less one.
    part_alignment : {"rigid", "none"}, default="rigid"
        ``"rigid"``: each part aligned to its reference before PCA, the limbs placed back
        relative to the torso as ``child_placement`` says (the paper); ``"none"``: parts kept
        in the body frame (an alternative to the paper, more robust on motions unlike
        the training ones).
    child_placement : {"joint", False, True}, default="joint"
        How each limb is placed relative to the torso (with ``part_alignment="rigid"``).
        ``"joint"``: its own regressed block, a rotation (6-D form) and offset about the
        limb's joint centre (:mod:`sklmotion.limbs`), the rotation learnt as a correction
        of the source limb's relative to the source torso (far from the training poses
        it falls back to copying it), read from the source limb's joint features and
        shape coefficients, pulled toward the placement the predicted bands imply as
        ``limb_band_weight`` says. ``False``: the paper's re-attachment of each limb on
        its overlap band at stitching time. ``True``: the placement regressed as
        translation and rotation vector, from the source's. Limbs correspond by part
        name. Why ``"joint"``: on realistic bodies the band re-attachment turns small
        band errors into whole-limb tilts; the joint placement lowered the shape error on
        all 20 unseen cases, by 2-61% (the band still wins where its bands are reliable:
        synthetic downstairs, by 4 mm). [MotionTransfer ``child_placement``]
    limb_band_weight : "auto" or float in [0, 1], default="auto"
        With ``child_placement="joint"``, how far each limb's regressed placement is
        pulled toward the one its predicted band implies
        (:func:`sklmotion.limbs.band_placements`). ``"auto"``: per limb, the weight that
        placed it best on the training motions held out in turn (GPs re-conditioned at
        the fitted hyperparameters, on at most 1500 pairs), cut on frames whose predicted
        bands fit each other worse than there (:func:`sklmotion.limbs.gated_band_weight`)
        and, by ``(p / r)**2``, where the regression is surer (posterior std ``p``) than
        there (median ``r``); in ``limb_band_weights_``. A number: that weight everywhere
        (``0``: the regressed placement alone). Why ``"auto"``: better than the regressed
        placement alone on all five synthetic novel motions (run_to_walk 14.6 -> 11.8
        mm); the gate keeps most gains where the band fails on unseen realistic poses,
        and the posterior-std cut lowered the realistic shape RMSE by 1.5% on average
        (up to 10%; synthetic 0.5-1.5%). [MotionTransfer joint placement: limb shape
        input and ``limb_band_weight``; ``limb_band_weight``: the band mix, re-measured]
    child_alignment_radius : float or None, default=1.0
        With ``part_alignment="rigid"``, a limb's vertices weigh ``exp(-(d / (r L))**2)``
        in its alignment (``d``: distance from the joint, ``L``: the limb's length;
        :class:`~sklmotion.parts.BodyPartPCA`), so its placement follows the segment next
        to the joint and its bending goes into its shape; ``None``: equal weights (the
        paper). Why ``1.0``: lower shape error on all 28 unseen cases of three realistic
        pairs (5% on average), neutral on a fourth; ``0.4`` gains more there but loses on
        the synthetic push. [MotionTransfer ``child_alignment_radius``]
    limb_correction_scale : float or None, default=3.0
        With ``child_placement="joint"``, a limb placement's learned correction (of
        copying the source rotation) is shrunk to its training mean by ``1 / (1 + (s /
        (scale * spread))**2)`` (``s``: its posterior std, ``spread``: the training
        corrections'; :func:`sklmotion.limbs.shrink_corrections`); ``None``: as
        regressed. Why ``3.0``: far from the training poses the arc-sine GP's mean runs
        far beyond any training correction (synthetic push, exact keyposes: 89.6 mm,
        52.1 shrunk); neutral on realistic pairs (0.997), where ``1.0`` costs up to
        14%. [MotionTransfer ``limb_correction_scale``]
    limb_offset : {"band", "regressed"}, default="band"
        With ``child_placement="joint"``, where each limb's joint sits on the torso.
        ``"band"``: where the limb's predicted band lies on its parent's predicted band,
        the limb turned by its placement's rotation
        (:func:`sklmotion.limbs.band_offsets`); ``"regressed"``: the offset as its
        placement block regresses it. Why ``"band"``: the offset of a limb's rigid fit
        moves with its bend (on unseen realistic motions the true offsets spread by up
        to 10 cm, the regressed ones missed by up to 11 cm) where the predicted bands
        are only as wrong as the predicted shapes; lower shape RMSE on 67 of 72 unseen
        cases of seven realistic pairs (geometric mean 0.88, at worst +5%; placed 0.92)
        and on four of the five synthetic novel motions (the fifth within 0.2%).
        [MotionTransfer ``limb_offset``]
    unit_scale : "auto" or float, default="auto"
        Factor from the captures' length unit to the model's, applied to each subject's
        vertices on the way in (``fit``, ``transfer``, ``predict_features``) and undone on
        the way out. ``"auto"``: per subject, the power of ten that makes it 0.54-5.4
        units tall (:func:`unit_scale_for`: 1 for people in metres); a number: that
        factor for both. ``floor`` and ``initial_translation`` are in the captures'
        units, the fitted stages in model units (:meth:`in_model_units`). Why ``"auto"``:
        the defaults were set in metres and feature blocks mix rotations and lengths;
        the same captures in millimetres came out 58 mm RMS apart. [MotionTransfer
        ``unit_scale``]
    foot_lock : bool, default=True
        With the grounded placement, hold each contact foot by bending its leg
        (:func:`sklmotion.placement.lock_feet`): its touching vertices' horizontal steps
        over a contact run are undone on the leg, fading from foot to hip. Why on: moving
        the body cannot hold two standing feet whose legs spread; on four realistic pairs
        skating fell from up to 0.084 m/s to 0.011, shape within +0.6 mm. [MotionTransfer
        ``foot_lock``]
    kernel : Kernel, dict or None, default=None
        GP kernel (None: ``ConstantKernel * ArcSine``, the paper's); see
        :class:`MotionTransferRegressor`.
    alpha : float or "learn", default="learn"
        GP noise variance on normalised targets, or ``"learn"``: a hyperparameter of
        each block's likelihood, within ``noise_bounds`` (see
        :class:`MotionTransferRegressor`).
    noise_bounds : pair of float, default=(0.1, 10.0)
        Bounds of the learned noise variance. Why the floor 0.1 (the paper's, 100 times
        the regressor's): consecutive DTW pairs share their correspondence error, which
        the likelihood reads as signal; lower floors did worse on every synthetic novel
        motion and on realistic bodies. [MotionTransfer ``noise_bounds``]
    optimizer : str or callable, default="fmin_l_bfgs_b"
        Likelihood maximiser (``"cg"`` for the paper's conjugate gradients).
    method : {"exact", "sparse", "auto"}, default="auto"
        Gaussian process of each block (see :class:`MotionTransferRegressor`): the full
        GP, the variational inducing-point GP (O(n m^2) time for ``m = n_inducing``), or
        exact up to 3000 training pairs and sparse above.
    n_inducing : int, default=300
        Inducing points per block of the sparse GP.
    max_run : int, default=3
        DTW run limit (consecutive horizontal or vertical steps).
    keypose_tolerance : int, default=2
        How many frames, in either sequence, a keypose may be off: each keypose moves
        within that window to where the association cost of the other keyposes puts
        it (see :class:`~sklmotion.densify.DTWDensifier`). ``0`` keeps the keyposes as
        exact anchors (the paper).
    correction, stitching : bool, default=True
        Shape reconstruction stages (paper 6.1 and 6.2); off gives the paper's raw output.
    n_neighbors : int, default=3
        Training meshes blended by the part correction.
    keep_bands, prediction_weight : bool, float, default=False, 0.0
        Correction variants of :class:`MeshReconstructor`: keep the predicted overlap
        bands fixed while correcting, and blend the prediction's own shape into the
        correction with this weight (``examples/correction_study.py`` measures them).
    max_training_meshes : int or None, default=1000
        Training meshes each part's correction keeps as neighbours, at most: a subset
        spread over the training poses (:class:`MeshReconstructor`); None: every training
        frame. Why 1000: the correction's neighbour search and the model's size grow
        with it, and a cap of 200 on realistic pairs moved the shape error by 0.02%.
        [PartCorrector ``max_training_meshes``]
    mirror : {"auto", True, False}, default="auto"
        Also learn the left-right mirror image of every training pair, both subjects
        mirrored (:mod:`sklmotion.mirror`), so that a new motion doing with one arm or
        leg what a training motion did with the other is near the training poses. The
        mirror maps are found on each subject's mesh in a symmetric pose: the rest
        poses given to :meth:`fit` (``source_rest``, ``target_rest``), or else the
        training frame nearest its own mirror image
        (:func:`~sklmotion.mirror.symmetric_frame`: a calibration T-pose at the start
        of a take, the moment before a jump). ``"auto"``: mirror when both poses are
        within :data:`~sklmotion.mirror.SYMMETRY_TOLERANCE` (1% of their size, RMS) of
        their mirror images (a rest pose given that is not: a warning), and not in the
        whole-body mode (no segmentations: one PCA of the whole body then has to hold
        every pose and its mirror image, and on the synthetic set 3 of its 5 novel
        motions got 8-21% worse); ``True``: mirror (an error where ``"auto"`` would
        not), whole body too; ``False``: never. ``mirror_poses_`` says which poses were
        used. The world placement, the start offset and the part correction's meshes
        read the captured pairs only (a mirror image starts on the other side; its
        triangles are resampled), and a motion is held out together with its mirror
        image where the fit holds training motions out. On the eight pairs of a
        realistic development set (MakeHuman bodies posed by real motion capture, 82
        unseen motions in both directions) it cut the shape RMSE by 8.6% with the rest
        poses (geometric mean; better on 60, worse by more than 10% on 4) and the placed
        RMSE by 4.4%; without them, from the most symmetric training frames (T-poses
        0.3-0.4% and jump take-offs 0.7-0.9% from symmetric; on one pair none within
        1%), by 8.0% and 4.3% (better on 52, worse by more than 10% on 1); the fit
        takes 2.5-3 times as long.
    max_pairs : int or None, default=None
        Cap on the dense training pairs the regressor is fitted on (long captures are
        redundant in time): every keypose row kept, the rest spread uniformly in time over
        each motion (:func:`~sklmotion.subsampling.subsample_by_time`). None: every pair.
    placement : {"grounded", "integrated"} or GroundedPlacement, default="grounded"
        Where each transferred frame is placed in the world. ``"grounded"``
        (:class:`~sklmotion.placement.GroundedPlacement` with its defaults): tilt and
        height above the floor from the source frame itself, heading changes and travel
        integrated from the source's own (scaled: a still source gives a still target),
        contact feet kept planted. A ``GroundedPlacement``: the same with its parameters
        (cloned at fit; searchable as ``placement__root_point`` and so on).
        ``"integrated"``: the paper's, integrating the regressed rigid displacements
        (errors accumulate: drift, hovering).
    up_axis, floor : default=None
        Up direction and floor height for the grounded placement (see
        :class:`~sklmotion.placement.GroundedPlacement`); None finds them from the
        training frames (or keeps a given ``GroundedPlacement``'s own).
    n_jobs : int or None, default=None
        Parallel GP block fits and reconstruction chunks.
    random_state : int or None, default=None
        Seeds the GP optimiser restarts.

    Attributes
    ----------
    source_unit_scale_, target_unit_scale_ : float
        The factor each subject's captures were multiplied by (``unit_scale``).
    source_size_ : float
        Median largest extent of the source's first training frames, in model units: a
        motion to transfer 5 or more times larger or smaller is refused (other units).
    source_rigid_, target_rigid_ : ~sklmotion.rigid.RigidDisplacementEncoder
    source_parts_, target_parts_ : ~sklmotion.parts.BodyPartPCA
    densifier_ : DTWDensifier
    dense_ : DenseCorrespondence
        The dense training pairs the regressor was fitted on (rigid block of ``Y``
        re-expressed per source frame, see Notes).
    regressor_ : MotionTransferRegressor
    training_rows_ : ndarray of int
        Rows of ``dense_`` the regressor was fitted on (all of them unless ``max_pairs``).
    limb_priors_ : dict
        ``child_placement="joint"`` only: the priors the limb placement blocks correct
        (:func:`sklmotion.limbs.fit_limb_priors`; copy the source limb's rotation).
    limb_band_weights_ : dict
        ``child_placement="joint"`` only: limb name -> ``{"weight": w, "scale": s,
        "std_ref": r}``, its band estimate's weight, the band residual above which it is
        cut, and the placement's median posterior std on the held-out motions below
        which it is cut.
    std_calibration_ : dict
        Block name -> how much larger the regression's errors were than its posterior
        std on training motions held out one at a time (empty with one training motion,
        nothing to hold out); it
        scales the deviations :meth:`transfer` reports (``shape_std``,
        ``limb_angle_std``).
    reconstructor_ : MeshReconstructor
    mirrored_ : bool
        Whether the training pairs' mirror images were learnt (``mirror``); ``dense_``
        then holds them after the captured pairs (pair ``k + n`` mirrors pair ``k``).
    mirror_poses_ : dict
        ``"source"`` / ``"target"`` -> ``{"sequence": k, "frame": f, "asymmetry": a}``:
        the pose each subject's mirror map was found on, frame ``f`` of its training
        motion ``k`` (both None for the rest pose given) and its distance from its
        mirror image over its size (:data:`~sklmotion.mirror.SYMMETRY_TOLERANCE`); for
        the subjects looked at, also when no pose was symmetric enough. Empty with
        ``mirror=False`` and in the whole-body mode with ``"auto"``.
    placement_ : GroundedPlacement or None
        Fitted with ``placement="grounded"``.
    target_leg_weights_ : list of (int, ndarray, ndarray) or None
        Grounded placement: per foot ``foot_lock`` holds, its index in ``target_feet_``
        of ``placement_``, its leg's vertices and how much each follows it (0 at the hip).
    start_offset_ : ndarray of shape (3,)
        Mean offset of the target's first training frame from the source's, in the
        source's body frame (the default start of :meth:`transfer`).
    target_faces_ : ndarray
    target_fps_ : float
        Frame rate of the first training target motion.
    source_fps_ : float
        Frame rate of the first training source motion (``sklmotion transfer`` takes it
        for an input that stores none).
    source_fingerprint_ : MeshFingerprint
        Topology of the source mesh (:func:`~sklmotion.fingerprint.mesh_fingerprint`):
        :meth:`transfer` refuses, naming what differs, a sequence on another mesh or re-indexed.

    Notes
    -----
    The transferred sequence has one frame per source frame, at the source's frame rate
    (the dense correspondence maps each source frame to one target frame). The target
    subject may be captured at another rate, so the target's rigid displacement used for
    training is the displacement between the target frames mapped to *consecutive source
    frames* (``phi(i-1) -> phi(i)``), not between consecutive target frames: the
    transferred body then travels at the right speed at the output frame rate.

    **Model selection.** For ``GridSearchCV``, ``cross_validate`` or ``learning_curve``
    over whole motions, one sample is one motion pair: ``X`` is a list of pairs, each a
    :class:`sklmotion.datasets.MotionPair` or a ``(source, target, keyposes,
    frame_map)`` tuple, and ``y`` is None. ``fit(X, source_segmentation=...,
    target_segmentation=...)`` trains on the pairs' keyposes (the segmentations pass
    through the search as fit parameters) and :meth:`score` is minus the shape RMSE of
    the transferred held-out motions against the frames their frame maps name. The
    folds then split motions, never frames of one motion; with several takes of one
    kind, ``GroupKFold`` with the kinds as ``groups`` keeps each kind on one side::

        search = GridSearchCV(MotionTransfer(), {"n_components": [5, 10]}, cv=KFold(3))
        search.fit(pairs, source_segmentation=seg_s, target_segmentation=seg_t)

    Both subjects' reference shapes (their first training frames) are assumed to face
    the same way, as the paper assumes all motions start at the same place and
    orientation; the transferred motion starts at the source sequence's first placement.

    Examples
    --------
    >>> from sklmotion.datasets import make_transfer_dataset  # doctest: +SKIP
    >>> data = make_transfer_dataset(random_state=0)  # doctest: +SKIP
    >>> model = MotionTransfer(n_components=10).fit(  # doctest: +SKIP
    ...     [p.source for p in data.train], [p.target for p in data.train],
    ...     [p.keyposes for p in data.train],
    ...     source_segmentation=data.source.segmentation,
    ...     target_segmentation=data.target.segmentation)
    >>> model.transfer(data.test[0].source)  # doctest: +SKIP
    MeshSequence(name='duck -> target', n_frames=77, n_vertices=5000, ...)
    """

    _param_rules = {
        "n_components": [Interval(numbers.Integral, 1), InstanceOf(Mapping, "a dict")],
        "part_alignment": [Options("rigid", "none")],
        "child_placement": [Bool(), Options("joint")],
        "limb_band_weight": [Interval(numbers.Real, 0, 1, closed="both"), Options("auto")],
        "child_alignment_radius": [None, Interval(numbers.Real, 0, None, closed="neither")],
        "limb_correction_scale": [None, Interval(numbers.Real, 0, None, closed="neither")],
        "limb_offset": [Options("band", "regressed")],
        "unit_scale": [Options("auto"), Interval(numbers.Real, 0, None, closed="neither")],
        "foot_lock": [Bool()],
        "mirror": [Bool(), Options("auto")],
        "alpha": [Interval(numbers.Real, 0, None, closed="neither"), Options("learn")],
        "max_run": [None, Interval(numbers.Integral, 1)],
        "keypose_tolerance": [Interval(numbers.Integral, 0)],
        **{p: [Bool()] for p in ("correction", "stitching", "keep_bands")},
        "n_neighbors": [Interval(numbers.Integral, 1)],
        "max_training_meshes": [None, Interval(numbers.Integral, 1)],
        "prediction_weight": [Interval(numbers.Real, 0, 1, closed="left")],
        "n_jobs": [None, Interval(numbers.Integral)],
        "placement": [Options("grounded", "integrated"),
                      InstanceOf(GroundedPlacement, "a GroundedPlacement")],
        "method": [Options("exact", "sparse", "auto")],
        "n_inducing": [Interval(numbers.Integral, 1)],
    }

    def __init__(
        self,
        n_components=40,
        part_alignment: str = "rigid",
        child_placement: bool | str = "joint",
        kernel=None,
        alpha="learn",
        noise_bounds=(0.1, 10.0),
        optimizer="fmin_l_bfgs_b",
        max_run: int = 3,
        correction: bool = True,
        stitching: bool = True,
        n_neighbors: int = 3,
        keep_bands: bool = False,
        prediction_weight: float = 0.0,
        max_pairs: int | None = None,
        placement: str = "grounded",
        up_axis=None,
        floor=None,
        n_jobs: int | None = None,
        random_state=None,
        keypose_tolerance: int = 2,
        method: str = "auto",
        n_inducing: int = 300,
        limb_band_weight="auto",
        child_alignment_radius: float | None = 1.0,
        limb_correction_scale: float | None = 3.0,
        limb_offset: str = "band",
        unit_scale="auto",
        foot_lock: bool = True,
        max_training_meshes: int | None = 1000,
        mirror="auto",
    ):
        self.n_components = n_components
        self.part_alignment = part_alignment
        self.child_placement = child_placement
        self.kernel = kernel
        self.alpha = alpha
        self.noise_bounds = noise_bounds
        self.optimizer = optimizer
        self.max_run = max_run
        self.correction = correction
        self.stitching = stitching
        self.n_neighbors = n_neighbors
        self.keep_bands = keep_bands
        self.prediction_weight = prediction_weight
        self.max_pairs = max_pairs
        self.placement = placement
        self.up_axis = up_axis
        self.floor = floor
        self.n_jobs = n_jobs
        self.random_state = random_state
        self.keypose_tolerance = keypose_tolerance
        self.method = method
        self.n_inducing = n_inducing
        self.limb_band_weight = limb_band_weight
        self.child_alignment_radius = child_alignment_radius
        self.limb_correction_scale = limb_correction_scale
        self.limb_offset = limb_offset
        self.unit_scale = unit_scale
        self.foot_lock = foot_lock
        self.max_training_meshes = max_training_meshes
        self.mirror = mirror

    # ------------------------------------------------------------------ fit
    def _child_placement(self):
        """``child_placement`` as the part encoders get it (no limb blocks in the body frame)."""
        return self.child_placement if self.part_alignment == "rigid" else False

    def fit(
        self,
        source_sequences: Sequence,
        target_sequences: Sequence[MeshSequence] | None = None,
        keyposes: Sequence | None = None,
        *,
        source_segmentation: Segmentation | None = None,
        target_segmentation: Segmentation | None = None,
        source_rest=None,
        target_rest=None,
    ) -> MotionTransfer:
        """Learn the transfer from paired training motions.

        Parameters
        ----------
        source_sequences, target_sequences : list of MeshSequence
            Training motions of each subject; ``source_sequences[k]`` and
            ``target_sequences[k]`` are the same kind of motion. The motions of one
            subject are on one mesh (its triangles may be listed in any order, rotated
            or flipped; the first motion's faces are kept). Or, with
            ``target_sequences`` and ``keyposes`` None, a list of motion pairs (the
            ``X`` of the class docstring's model-selection layout).
        keyposes : list of array-like of shape (n_keyposes, 2)
            Per pair, ``(source frame, target frame)`` correspondences marked by the user.
        source_segmentation, target_segmentation : Segmentation or None
            Body parts of each subject (both or neither; None = whole-body mode).
        source_rest, target_rest : array-like of shape (n_vertices, 3), optional
            Each subject's mesh in a symmetric pose (a rest pose: standing, arms in a T
            or an A), in the captures' vertex order (any unit): where each vertex's
            mirror image lies is found on it, to add the mirror image of every training
            pair (``mirror``; without them, on the most symmetric training frames).
            One whose edges are not, up to a scale, about as long as the first training
            frame's (another vertex order) is refused.

        Returns
        -------
        self
        """
        check_params(self)
        src, tgt, keys, seg_s, seg_t = check_training_input(
            source_sequences, target_sequences, keyposes, source_segmentation,
            target_segmentation)
        for who, seqs in (("source", src), ("target", tgt)):
            setattr(self, f"{who}_unit_scale_", unit_scale_for(seqs)
                    if self.unit_scale == "auto" else float(self.unit_scale))
        src = [scaled_sequence(q, self.source_unit_scale_) for q in src]
        tgt = [scaled_sequence(q, self.target_unit_scale_) for q in tgt]
        self.source_size_ = float(np.median([sequence_height(q) for q in src]))
        n_motions = len(src)
        mirrors, self.mirror_poses_ = training_mirrors(self, src, tgt, seg_s, seg_t,
                                                       source_rest, target_rest)
        self.mirrored_ = mirrors is not None
        if self.mirrored_:  # the mirror images after the motions, the same keyposes
            src = src + [mirror_sequence(q, mirrors[0]) for q in src]
            tgt = tgt + [mirror_sequence(q, mirrors[1]) for q in tgt]
            keys = keys + keys

        parts_params = dict(n_components=self.n_components, part_alignment=self.part_alignment,
                            child_placement=self._child_placement(),
                            child_alignment_radius=self.child_alignment_radius,
                            random_state=self.random_state)
        Xs, ls, self.source_rigid_, Zs, self.source_parts_ = fit_subject_encoders(
            src, seg_s, **parts_params)
        Xt, lt, self.target_rigid_, Zt, self.target_parts_ = fit_subject_encoders(
            tgt, seg_t, **parts_params)
        self.densifier_ = fit_densifier(self, Zs, Zt, ls, lt, keys)
        dense = self.densifier_.dense_

        learnt = training_targets(self, dense, Xs, Xt, ls, lt, n_motions)
        Y, self.start_offset_ = learnt["Y"], learnt["start_offset"]
        if learnt["limb_priors"] is not None:
            self.limb_priors_ = learnt["limb_priors"]
        dense.Y = Y
        self.dense_ = dense
        self.training_rows_ = np.arange(len(dense)) if self.max_pairs is None else \
            subsample_by_time(dense.pair, dense.is_keypose, self.max_pairs)
        captured = dense.pair < n_motions  # the world placement: captured motions only
        frames_s, frames_t = int(np.sum(ls[:n_motions])), int(np.sum(lt[:n_motions]))
        self.placement_ = fit_world_placement(
            self, Xs[:frames_s], Xt[:frames_t], src[:n_motions], tgt[:n_motions], seg_s, seg_t,
            source_rows=learnt["source_rows"][captured],
            target_rows=learnt["target_rows"][captured], groups=dense.pair[captured])
        self.target_leg_weights_ = None if self.placement_ is None else \
            target_leg_weights(self)

        self.regressor_ = MotionTransferRegressor(
            kernel=self.kernel, alpha=self.alpha, noise_bounds=self.noise_bounds,
            source_blocks=placement_inputs(self.source_parts_.blocks_)
            if self._child_placement() == "joint" else self.source_parts_.blocks_,
            target_blocks=self.target_parts_.blocks_,
            target_encoder=FrozenEstimator(self.target_parts_), optimizer=self.optimizer,
            method=self.method, n_inducing=self.n_inducing,
            n_jobs=self.n_jobs, random_state=self.random_state,
        ).fit(dense.X[self.training_rows_], Y[self.training_rows_])
        rows = held_out_rows(self, dense)
        motion = dense.pair % n_motions  # a motion is held out with its mirror image
        held_out = held_out_fit(self, dense, Y, rows, motion)
        if self._child_placement() == "joint":
            self.limb_band_weights_ = fit_transfer_band_weights(self, dense, Y, rows,
                                                                held_out, motion)
        self.std_calibration_ = fit_std_calibration(self.regressor_, Y[rows], held_out)
        # the correction's meshes: captured ones only (a mirror image's triangles are
        # resampled, and those along the plane can collapse)
        self.reconstructor_ = MeshReconstructor(
            correction=self.correction, stitching=self.stitching and len(seg_t.names) > 1,
            align_children=self.part_alignment == "rigid" and not self._child_placement(),
            n_neighbors=self.n_neighbors, keep_bands=self.keep_bands,
            prediction_weight=self.prediction_weight,
            max_training_meshes=self.max_training_meshes, n_jobs=self.n_jobs,
            progress=False,
        ).fit(Zt[:frames_t, N_RIGID:], tgt[0].faces, seg_t)
        self.target_faces_ = tgt[0].faces
        self.target_fps_ = tgt[0].fps
        self.source_fps_ = src[0].fps
        self.n_source_vertices_ = src[0].n_vertices
        self.source_fingerprint_ = mesh_fingerprint(src[0].faces, src[0].n_vertices)
        return self

    # ------------------------------------------------------------------ transfer
    def predict_features(self, sequence: MeshSequence, return_std: bool = False):
        """Target features (and per-block posterior std) for every source frame."""
        return self._features(self._checked_source(sequence), return_std)

    def _checked_source(self, sequence: MeshSequence) -> MeshSequence:
        """A source motion checked against the training source, in model units."""
        check_is_fitted(self, "regressor_")
        check_source_motion(self, sequence)
        return self.in_model_units(sequence, "source")

    def in_model_units(self, sequence: MeshSequence, subject: str = "source") -> MeshSequence:
        """``sequence`` of the ``subject`` (``"source"`` or ``"target"``) in the units
        the fitted stages work in: its vertices times ``<subject>_unit_scale_``."""
        check_is_fitted(self, "regressor_")
        if subject not in ("source", "target"):
            raise ValueError(f"subject must be 'source' or 'target'; got {subject!r}")
        return scaled_sequence(sequence, getattr(self, f"{subject}_unit_scale_", 1.0))

    def _features(self, sequence: MeshSequence, return_std: bool):
        """Target features of a source sequence already in model units."""
        Z = self.source_rigid_.transform(sequence.to_X())
        X = self.source_parts_.transform(Z)
        if self._child_placement() != "joint":
            return self.regressor_.predict(X, return_std=return_std)
        Y, std = self.regressor_.predict(X, return_std=True)
        Y = limb_placements(self, X, Y, std)
        return (Y, std) if return_std else Y

    def transfer(
        self,
        sequence: MeshSequence,
        initial_rotation=None,
        initial_translation=None,
        raw: bool = False,
    ) -> MeshSequence:
        """The source motion ``sequence`` performed by the target subject.

        Parameters
        ----------
        sequence : MeshSequence
            A motion of the source subject (its mesh topology).
        initial_rotation, initial_translation : array-like, optional
            Placement of the first transferred frame; default: the source sequence's
            first placement, shifted by ``start_offset_`` (where the target stood
            relative to the source at the start of the training motions, e.g. its
            centroid is higher for a taller subject), so the target starts where the
            source starts.
        raw : bool, default=False
            Skip correction and stitching: the parts decoded from PCA, the limbs
            re-attached to the torso on their bands (unless their placement is
            regressed), overlaps averaged, then placed (the paper's "raw output").

        Returns
        -------
        MeshSequence
            Target mesh, one frame per source frame at the source's fps. Its
            ``metadata["posterior_std"]`` holds the regressor's posterior standard
            deviation per frame and block (``metadata["blocks"]`` names the blocks): the
            model's own estimate of how far each pose is from what it was trained on.
            The same in units to read, scaled by ``std_calibration_``:
            ``metadata["shape_std"]``, part name -> ``(n_frames,)`` RMS deviation of the
            part's vertices in its own frame (in the target captures' units), and
            ``metadata["limb_angle_std"]``, limb name -> ``(n_frames,)`` deviation of
            its rotation relative to the torso, in degrees (joint placement only);
            ``metadata["std_calibration"]`` is ``"held out"``, or ``"one training
            motion"`` / ``"earlier version"`` where the deviations are not calibrated.
        """
        name = sequence.name
        sequence = self._checked_source(sequence)
        Y, std = self._features(sequence, return_std=True)
        scale = getattr(self, "target_unit_scale_", 1.0)
        if initial_translation is not None:
            initial_translation = np.asarray(initial_translation, dtype=float) * scale
        reconstructor = self.reconstructor_
        if raw:  # same fitted state, stages off: a shallow copy with other parameters
            reconstructor = copy.copy(reconstructor)
            reconstructor.correction = reconstructor.stitching = False
        parts = self.target_parts_.inverse_transform_parts(Y)
        out = placed_target(self, sequence, reconstructor, parts, Y, initial_rotation,
                            initial_translation)
        if scale != 1.0:  # back in the target captures' units
            out = MeshSequence(out.vertices / scale, out.faces, fps=out.fps,
                               metadata=out.metadata)
        out.name = f"{name} -> target" if name else "transferred"
        out.metadata["posterior_std"] = std
        out.metadata["blocks"] = list(self.regressor_.block_names_)
        out.metadata.update(readable_std(self, std))
        return out

    def score(self, X, y=None) -> float:
        """Minus the shape RMSE of the transferred motions of X (greater is better).

        Each motion pair of ``X`` is transferred (:meth:`transfer`) and compared, frame
        by frame after a rigid alignment (:func:`sklmotion.metrics.shape_rmse`), with
        the target frames its frame map names. The errors of all frames are pooled, so
        longer motions weigh more.

        Parameters
        ----------
        X : list of motion pairs
            Each an object with ``source``, ``target`` and ``correspondence`` (the target
            frame of every source frame), such as :class:`sklmotion.datasets.MotionPair`,
            or a ``(source, target, keyposes, frame_map)`` tuple. The keyposes are not
            used here.
        y : None
            Ignored (the targets are part of ``X``).

        Returns
        -------
        score : float
            ``-sqrt(mean over all frames and vertices of the squared distance)``.
        """
        from sklmotion.metrics import shape_rmse

        check_is_fitted(self, "regressor_")
        pairs = unpack_pairs(X, need_truth=True)
        if not pairs:
            raise ValueError("X is empty: give at least one motion pair to score")
        squared, frames = 0.0, 0
        for k, (source, target, _, frame_map) in enumerate(pairs):
            frame_map = check_frame_map(frame_map, source, target, f"X[{k}]")
            out = self.transfer(source)
            squared += shape_rmse(target.vertices[frame_map], out.vertices) ** 2 * len(frame_map)
            frames += len(frame_map)
        return -float(np.sqrt(squared / frames))
