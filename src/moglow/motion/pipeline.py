"""The invertible motion feature pipeline: Motion at the target rate <-> standardised features.

Features per frame, in order (names in `MotionPipeline.feature_names`):
- root as deltas (`root="deltas"`, full-body corpora): `root.dx`, `root.dz`, `root.dyaw` (see `root.py`),
  then the hips relative to the smoothed root frame: `<root>.position.x/y/z` (y = hip height,
  BVH units) and `<root>.expmap.x/y/z` (the hips' rotation with the heading removed);
- every selected joint but the root: `<joint>.expmap.x/y/z`, its local rotation as an
  exponential map (radians) continuous in time.
With `root="hip-centric"` (upper-body systems) the root's translation and rotation are not
features. Features are standardised by the mean and std of the fitted corpus (std floored at
`std_floor` so constant channels stay finite).

`inverse` returns a Motion on the full original skeleton: joints that are not features
(fingers, legs in upper-body, translations of non-root joints) take the corpus mean pose
(rotations: the principal-eigenvector quaternion mean). The mean pose's root stands at the
origin at the mean hip height with the mean hip rotation less its heading; hip-centric
motions keep that root throughout.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from moglow.errors import ConfigError
from moglow.motion.joints import hand_joints, mirror_pairs, select_joints
from moglow.motion.kinematics import forward_kinematics_arrays
from moglow.motion.mirror import forward_direction, lateral_axis, mirror_motion
from moglow.motion.resample import phase_sequences, resample
from moglow.motion.root import (
    from_root_frame,
    heading_angles,
    integrate_root,
    root_deltas,
    root_trajectory,
    to_root_frame,
    yaw_quat,
)
from moglow.motion.rotations import expmap_to_quat, quat_multiply, quat_to_expmap_continuous
from moglow.motion.skeleton import Motion, Skeleton

FORMAT_VERSION = 1
ROOT_MODES = ("hip-centric", "deltas")
OLD_ROOT_MODES = {"full-body": "deltas"}  # old name -> name, as corpora and checkpoints saved before the rename hold it


@dataclass
class PipelineConfig:
    """fps: target frame rate; joints: preset name or joint names; root: "hip-centric" (the
    root's translation and heading removed) or "deltas" (the root moves by per-frame floor
    deltas); mirror: mirrored copies are used (fit includes them); mirror_overrides: extra
    {name: partner} mirror pairs; std_floor: the smallest std used to standardise."""

    fps: float = 20.0
    joints: str | list[str] = "upper-body"
    root: str = "hip-centric"
    mirror: bool = True
    mirror_overrides: dict[str, str] | None = None
    std_floor: float = 1e-3

    def __post_init__(self) -> None:
        if self.root not in ROOT_MODES:
            raise ConfigError(f"pipeline config: root: {self.root!r} is not one of {', '.join(ROOT_MODES)}.")
        if not self.fps > 0:
            raise ConfigError(f"pipeline config: fps: {self.fps!r} is not a positive frame rate.")
        if not self.std_floor > 0:
            raise ConfigError(f"pipeline config: std_floor: {self.std_floor!r} must be positive, e.g. 1e-3.")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> PipelineConfig:
        """Inverse of to_dict; also reads the old root mode names (OLD_ROOT_MODES)."""
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ConfigError(f"pipeline config: unknown fields {', '.join(sorted(unknown))}; remove them.")
        root = d.get("root", cls.root)
        return cls(**{**d, "root": OLD_ROOT_MODES.get(root, root)})


def _quat_scatter(quats: np.ndarray) -> np.ndarray:
    """(T, J, 4) -> (J, 4, 4): per joint, the sum over frames of q q^T (sign-free)."""
    per_joint = quats.transpose(1, 0, 2)
    return np.matmul(per_joint.transpose(0, 2, 1), per_joint)


def _quat_mean(scatter: np.ndarray) -> np.ndarray:
    """(J, 4, 4) scatter -> (J, 4) mean rotations: the principal eigenvectors, with w >= 0."""
    mean = np.linalg.eigh(scatter)[1][..., -1]
    return mean * np.where(mean[:, 3:] < 0, -1.0, 1.0)


def _expmaps(quats: np.ndarray) -> np.ndarray:
    """(T, J, 4) -> (T, J, 3) exponential maps continuous in time, first frame's angle <= pi."""
    return quat_to_expmap_continuous(quats * np.where(quats[:1, :, 3:] < 0, -1.0, 1.0))


class MotionPipeline:
    """Features of the joints `config.joints` of `skeleton`; `fit` before `transform`."""

    def __init__(self, config: PipelineConfig, skeleton: Skeleton):
        self.config = config
        self.skeleton = skeleton
        self.selected = select_joints(skeleton, config.joints)
        self.pairs = mirror_pairs(skeleton, config.mirror_overrides)
        self.lateral_axis = lateral_axis(skeleton, self.pairs)
        self.forward = forward_direction(skeleton, self.pairs)
        self._mean_rotations: np.ndarray | None = None
        self._mean_positions: np.ndarray | None = None
        self._mean: np.ndarray | None = None
        self._std: np.ndarray | None = None

    # -- layout ---------------------------------------------------------------------------
    @property
    def _rotation_joints(self) -> list[int]:
        return [j for j in self.selected if self.skeleton.parents[j] >= 0]

    @property
    def _full_body(self) -> bool:
        return self.config.root == "deltas"

    @property
    def feature_names(self) -> list[str]:
        names = []
        if self._full_body:
            root = self.skeleton.names[0]
            names += ["root.dx", "root.dz", "root.dyaw"]
            names += [f"{root}.position.{a}" for a in "xyz"] + [f"{root}.expmap.{a}" for a in "xyz"]
        names += [f"{self.skeleton.names[j]}.expmap.{a}" for j in self._rotation_joints for a in "xyz"]
        return names

    @property
    def num_features(self) -> int:
        return len(self.feature_names)

    @property
    def num_root_features(self) -> int:
        """The leading root-motion features (dx, dz, dyaw): 3 for full body, 0 hip-centric."""
        return 3 if self._full_body else 0

    @property
    def feature_mean(self) -> np.ndarray:
        """(D,) float64 mean of the raw features over the fitted corpus."""
        self._check_fitted()
        return self._mean.copy()

    @property
    def feature_std(self) -> np.ndarray:
        """(D,) float64 std of the raw features (floored at `config.std_floor`)."""
        self._check_fitted()
        return self._std.copy()

    @property
    def hand_joints(self) -> tuple[int, int]:
        """(right, left) hand joint indices in the full skeleton."""
        return hand_joints(self.skeleton)

    # -- checks ---------------------------------------------------------------------------
    def _check_motion(self, motion: Motion, at_target_rate: bool = True) -> None:
        if motion.skeleton.names != self.skeleton.names:
            raise ConfigError(
                f"motion pipeline: the motion's skeleton ({motion.skeleton.num_joints} joints) is not the "
                f"pipeline's ({self.skeleton.num_joints} joints: {', '.join(self.skeleton.names[:4])}, ...); "
                "use takes recorded on one skeleton."
            )
        if at_target_rate and abs(motion.fps - self.config.fps) > 1e-6 * self.config.fps:
            raise ConfigError(
                f"motion pipeline: the motion is at {motion.fps:g} fps, the pipeline at {self.config.fps:g}; "
                "convert it with `to_target_rate` first."
            )

    def _check_fitted(self) -> None:
        if self._mean is None:
            raise ConfigError("motion pipeline: not fitted; call `fit` on the training motions first.")

    # -- fitting --------------------------------------------------------------------------
    def root_trajectory(self, motion: Motion) -> tuple[np.ndarray, np.ndarray]:
        """The smoothed floor trajectory of `motion`: positions_xz (T, 2), heading (T,) radians."""
        return root_trajectory(motion.positions[:, 0], motion.rotations[:, 0], motion.fps, self.forward)

    def _raw_features(self, motion: Motion) -> np.ndarray:
        parts = []
        if self._full_body:
            hips_pos, hips_rot = motion.positions[:, 0], motion.rotations[:, 0]
            xz, heading = self.root_trajectory(motion)
            offset, rotation = to_root_frame(hips_pos, hips_rot, xz, heading)
            parts += [root_deltas(xz, heading), offset, _expmaps(rotation[:, None])[:, 0]]
        joints = self._rotation_joints
        parts.append(_expmaps(motion.rotations[:, joints]).reshape(motion.num_frames, 3 * len(joints)))
        return np.concatenate(parts, axis=1)

    def fit(self, motions: list[Motion]) -> MotionPipeline:
        """Fit the mean pose and the feature mean/std on `motions` (at `config.fps`, the
        training split); with `config.mirror` their mirrored copies are included."""
        if not motions:
            raise ConfigError("motion pipeline: fit got no motions; give the training split's takes.")
        for m in motions:
            self._check_motion(m)
        if self.config.mirror:
            motions = list(motions) + [self.mirror(m) for m in motions]
        frames = sum(m.num_frames for m in motions)
        self._mean_rotations = _quat_mean(sum(_quat_scatter(m.rotations) for m in motions))
        self._mean_positions = sum(m.positions.sum(axis=0) for m in motions) / frames
        level = [
            quat_multiply(yaw_quat(-heading_angles(m.rotations[:, 0], self.forward)), m.rotations[:, 0])
            for m in motions
        ]
        self._mean_rotations[0] = _quat_mean(sum(_quat_scatter(q[:, None]) for q in level))[0]
        self._mean_positions[0] = [0.0, self._mean_positions[0, 1], 0.0]
        features = np.concatenate([self._raw_features(m) for m in motions])
        self._mean = features.mean(axis=0)
        self._std = np.maximum(features.std(axis=0), self.config.std_floor)
        return self

    # -- transforms -----------------------------------------------------------------------
    def to_target_rate(self, motion: Motion) -> list[Motion]:
        """Phase-offset sequences of `motion` at `config.fps` (60 -> 20 fps: three)."""
        self._check_motion(motion, at_target_rate=False)
        return phase_sequences(motion, self.config.fps)

    def mirror(self, motion: Motion) -> Motion:
        """`motion` mirrored left/right across the sagittal plane (see `mirror.py`)."""
        self._check_motion(motion, at_target_rate=False)
        return mirror_motion(motion, self.pairs, self.lateral_axis)

    def transform(self, motion: Motion) -> np.ndarray:
        """(T, D) float32 standardised features of `motion` (at `config.fps`)."""
        self._check_fitted()
        self._check_motion(motion)
        return ((self._raw_features(motion) - self._mean) / self._std).astype(np.float32)

    def mean_pose(self) -> Motion:
        """The corpus mean pose (1 frame at `config.fps`)."""
        self._check_fitted()
        return Motion(
            self.skeleton, self.config.fps, self._mean_rotations[None].copy(), self._mean_positions[None].copy()
        )

    def inverse(
        self,
        features: np.ndarray,
        fps: float | None = None,
        root_trajectory: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> Motion:
        """Motion on the full skeleton from (T, D) standardised features. Full-body: the root
        integrates from the origin facing +heading 0, or follows `root_trajectory`
        (positions_xz (T, 2), heading (T,)). Resampled to `fps` if given."""
        self._check_fitted()
        features = np.asarray(features, dtype=np.float64)
        if features.ndim != 2 or features.shape[1] != self.num_features:
            raise ConfigError(
                f"motion pipeline: inverse got features of shape {features.shape}; expected (frames, "
                f"{self.num_features}) as made by this pipeline's transform."
            )
        values = features * self._std + self._mean
        T = len(values)
        rotations = np.repeat(self._mean_rotations[None], T, axis=0)
        positions = np.repeat(self._mean_positions[None], T, axis=0)
        if self._full_body:
            if root_trajectory is None:
                root_trajectory = integrate_root(values[:, :3])
            xz, heading = (np.asarray(a, dtype=np.float64) for a in root_trajectory)
            if xz.shape != (T, 2) or heading.shape != (T,):
                raise ConfigError(
                    f"motion pipeline: root_trajectory has shapes {xz.shape}, {heading.shape}; expected "
                    f"({T}, 2) and ({T},), one row per feature frame."
                )
            positions[:, 0], rotations[:, 0] = from_root_frame(
                values[:, 3:6], expmap_to_quat(values[:, 6:9]), xz, heading
            )
            values = values[:, 9:]
        rotations[:, self._rotation_joints] = expmap_to_quat(values.reshape(T, len(self._rotation_joints), 3))
        motion = Motion(self.skeleton, self.config.fps, rotations, positions)
        if fps is not None and abs(fps - self.config.fps) > 1e-9 * fps:
            motion = resample(motion, fps)
        return motion

    def hip_centric_positions(self, motion: Motion) -> np.ndarray:
        """(T, J, 3) world joint positions with the root at the origin (x, y and z zeroed) and
        the root's heading removed, so the body faces `forward` at every frame; the input of
        `moglow.style` (hand height is relative to the hips, Y up, BVH units)."""
        self._check_motion(motion, at_target_rate=False)
        hips = motion.rotations[:, 0]
        rotations = motion.rotations.copy()
        rotations[:, 0] = quat_multiply(yaw_quat(-heading_angles(hips, self.forward)), hips)
        positions = motion.positions.copy()
        positions[:, 0] = 0.0
        return forward_kinematics_arrays(self.skeleton, rotations, positions)[1]

    # -- persistence ----------------------------------------------------------------------
    def to_dict(self) -> dict:
        """Everything as JSON-able lists (pipeline.json)."""

        def listed(a):
            return None if a is None else a.tolist()

        return {
            "format_version": FORMAT_VERSION,
            "config": self.config.to_dict(),
            "skeleton": self.skeleton.to_dict(),
            "selected": [int(j) for j in self.selected],
            "pairs": self.pairs.tolist(),
            "lateral_axis": int(self.lateral_axis),
            "forward": self.forward.tolist(),
            "mean_rotations": listed(self._mean_rotations),
            "mean_positions": listed(self._mean_positions),
            "feature_mean": listed(self._mean),
            "feature_std": listed(self._std),
        }

    @classmethod
    def from_dict(cls, d: dict) -> MotionPipeline:
        if d.get("format_version") != FORMAT_VERSION:
            raise ConfigError(
                f"pipeline.json: format_version {d.get('format_version')!r} is not {FORMAT_VERSION}; "
                "prepare the corpus again with this version of moglow."
            )
        pipe = cls(PipelineConfig.from_dict(d["config"]), Skeleton.from_dict(d["skeleton"]))
        pipe.selected = list(d["selected"])
        pipe.pairs = np.array(d["pairs"], dtype=np.int64)
        pipe.lateral_axis = int(d["lateral_axis"])
        pipe.forward = np.array(d["forward"], dtype=np.float64)

        def array(key):
            return None if d[key] is None else np.array(d[key], dtype=np.float64)

        pipe._mean_rotations, pipe._mean_positions = array("mean_rotations"), array("mean_positions")
        pipe._mean, pipe._std = array("feature_mean"), array("feature_std")
        pipe._check_statistics()
        return pipe

    def _check_statistics(self) -> None:
        """ConfigError unless the saved statistics are finite, have one value per feature (and
        per selected joint) and the standard deviations are positive."""
        shapes = {
            "feature_mean": (self._mean, (self.num_features,)),
            "feature_std": (self._std, (self.num_features,)),
            "mean_rotations": (self._mean_rotations, None),
            "mean_positions": (self._mean_positions, None),
        }
        for name, (value, shape) in shapes.items():
            if value is None:
                continue
            if shape is not None and value.shape != shape:
                problem = f"has shape {value.shape}, not {shape}"
            elif not np.isfinite(value).all():
                problem = "holds NaN or infinite values"
            else:
                continue
            raise ConfigError(f"pipeline: {name} {problem}; the file was edited or damaged: prepare the corpus again")
        if self._std is not None and not (self._std > 0).all():
            raise ConfigError("pipeline: feature_std holds values <= 0; the file was damaged: prepare the corpus again")
