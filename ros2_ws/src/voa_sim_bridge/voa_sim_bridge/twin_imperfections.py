"""How far the twin is from the lab: seeded sensor, placement, mesh and calibration errors.

The MuJoCo twin predicts with the same meshes and poses that the helper and the actor use, so
without this module its readings agree with the artifact's predictions to ~0.1 mm. The lab does
not: the paper's lab Table I for HOLDER has lidar mean errors of 0.8-3.9 mm per configuration
and depth-mask IoU of 0.3-0.6, and names the causes (sensor noise, mesh scale, mesh/object
mismatch, object placement, distance). A :class:`TwinProfile` holds one parameter per cause;
the sensors (:mod:`voa_sim_bridge.sim_sensors`) and the observers (``voa collect``, the
``sim_world`` node, ``voa trial``) apply it with seeded draws.

Profiles (:data:`PROFILES`)
---------------------------
``ideal``
    Every error zero: today's twin, reading for reading (bit for bit, tested).
``lab``
    Values chosen so that the twin's Table I for HOLDER (``voa collect --profile lab`` then
    ``voa evaluate``) matches the paper's lab Table I (docs/reproduction.md, "How far the twin
    is from the lab").
``datasheet``
    ``lab`` with the LDS-01's errors at the datasheet's limits read as two standard deviations
    (the vendor's worst case): a pessimistic bound on the lidar, not a calibration.

Which draw is per what
----------------------
Each error is drawn where the real one arises (keys of :func:`stream`):

* per **reading** (a revolution or a frame): per-beam range noise (precision), the range bias
  of the reading (accuracy), beam-angle jitter per packet, lost returns (grazing incidence,
  dark / specular surface), lost packets; depth noise, edge pixels, specular holes;
* per **placement** (the object set down or dropped; the sensor moved to a configuration):
  object position / yaw offsets (hand placement only: a dropped object's pose is what it is),
  the sensor's repeatability error;
* per **session** (one seed: the lab's day): the real object's scale against its mesh and each
  configuration's calibration error (where the mount for configuration ``x`` really is).

LDS-01 range error (ROBOTIS datasheet)
--------------------------------------
Range 120-3,500 mm; accuracy +-15 mm below 500 mm and +-5.0 % of the range from 500 mm;
precision +-10 mm below 500 mm and +-3.5 % from 500 mm; 300 +- 10 rpm; 1 degree resolution;
ranges reported in whole millimetres. Here *accuracy* is a bias shared by all beams of one
reading (std ``accuracy_near_m`` below ``band_edge_m``, ``accuracy_far_frac`` x range above)
and *precision* an independent per-beam error (std ``precision_near_m`` /
``precision_far_frac`` x range). Both read the datasheet's +- as limits, not standard
deviations: ``datasheet`` takes them as 2 sigma; ``lab`` is fitted to the paper's readings.

Depth camera (RealSense D4xx)
-----------------------------
Stereo depth RMS error grows with the square of the distance, ``sigma(z) = noise_at_1m * z^2``
(Intel's model: ``z^2 * subpixel / (focal_px * baseline)``); pixels at depth edges are invalid
with probability ``edge_invalid_prob`` (stereo matching fails across a discontinuity), pixels
that the projector's / second imager's baseline ``shadow_baseline_m`` occludes are invalid, and
specular patches leave holes (a fraction ``specular_hole_frac`` of the object's pixels, discs of
radius ``specular_hole_radius_px``); depth is quantised to ``quantum_m`` (z16: 1 mm).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DEFAULT_PROFILE",
    "PROFILES",
    "DepthErrorModel",
    "LidarErrorModel",
    "PlacementErrorModel",
    "SessionDraw",
    "TwinProfile",
    "apply_depth_errors",
    "get_profile",
    "lidar_beam_angles_jittered",
    "lidar_incidence",
    "apply_lidar_range_errors",
    "perturb_object_pose",
    "perturb_sensor_pose",
    "scaled_pose",
    "scaled_object",
    "stream",
    "LDS01_BEAMS_PER_PACKET",
]

#: The LDS-01 sends 60 packets of 6 readings per revolution; a lost packet loses 6 beams.
LDS01_BEAMS_PER_PACKET = 6

# Stream identifiers of :func:`stream` (distinct from the trials' own streams by the tag).
_TAG = 0x7475  # "tu": twin imperfections
STREAM_SESSION = 1
STREAM_OBJECT_PLACEMENT = 2
STREAM_SENSOR_PLACEMENT = 3
STREAM_READING = 4
STREAM_DROP = 5


def stream(seed: int, kind: int, *key: int) -> np.random.Generator:
    """A generator for one draw of the imperfection model, from ``(seed, kind, *key)`` only.

    The readings therefore do not depend on the order in which poses, configurations or
    episodes are visited, nor on how they are split over worker processes.
    """
    ss = np.random.SeedSequence(int(seed) & 0xFFFFFFFF, spawn_key=(_TAG, int(kind), *map(int, key)))
    return np.random.default_rng(ss)


def _check(obj: Any) -> None:
    for f in fields(obj):
        v = getattr(obj, f.name)
        vals = v if isinstance(v, tuple) else (v,)
        for x in vals:
            if not (isinstance(x, (int, float)) and math.isfinite(float(x)) and float(x) >= 0):
                raise ValueError(
                    f"{type(obj).__name__}.{f.name} must be finite and >= 0, got {v!r}"
                )


@dataclass(frozen=True)
class LidarErrorModel:
    """LDS-01 reading errors (see the module docstring). Lengths m, angles rad.

    Attributes
    ----------
    band_edge_m : float
        The datasheet's band edge (0.5 m): absolute errors below, relative above.
    accuracy_near_m, accuracy_far_frac : float
        Std of the reading's range bias (shared by all its beams).
    precision_near_m, precision_far_frac : float
        Std of the independent per-beam range error.
    angle_jitter_rad : float
        Std of each packet's beam-angle offset (motor speed variation within a revolution).
    grazing_start_rad, grazing_full_rad : float
        Incidence angles (from the surface normal) where returns start to be lost and where all
        are lost (linear in between); ``>= pi/2`` disables the loss.
    surface_loss_prob : float
        Probability that a return off the object is lost (dark or specular patches).
    packet_loss_prob : float
        Probability that a 6-beam packet is lost (its beams NaN: not measured).
    quantum_m : float
        Reported range resolution (the LDS-01 reports whole mm: 0.001); 0 = exact.
    """

    band_edge_m: float = 0.5
    accuracy_near_m: float = 0.0
    accuracy_far_frac: float = 0.0
    precision_near_m: float = 0.0
    precision_far_frac: float = 0.0
    angle_jitter_rad: float = 0.0
    grazing_start_rad: float = math.pi / 2
    grazing_full_rad: float = math.pi / 2
    surface_loss_prob: float = 0.0
    packet_loss_prob: float = 0.0
    quantum_m: float = 0.0

    def __post_init__(self) -> None:
        _check(self)
        if self.grazing_full_rad < self.grazing_start_rad:
            raise ValueError("grazing_full_rad must be >= grazing_start_rad")
        if self.surface_loss_prob > 1 or self.packet_loss_prob > 1:
            raise ValueError("probabilities must lie in [0, 1]")

    @property
    def is_ideal(self) -> bool:
        """True when the model changes nothing."""
        return self == LidarErrorModel(band_edge_m=self.band_edge_m)

    def bias_std(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        """Std of the reading's bias at ranges ``r`` (m), same shape."""
        return np.where(r < self.band_edge_m, self.accuracy_near_m, self.accuracy_far_frac * r)

    def noise_std(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        """Std of the per-beam error at ranges ``r`` (m), same shape."""
        return np.where(r < self.band_edge_m, self.precision_near_m, self.precision_far_frac * r)


@dataclass(frozen=True)
class DepthErrorModel:
    """Depth camera (RealSense D4xx) reading errors. Lengths m.

    Attributes
    ----------
    noise_at_1m : float
        Depth error std at 1 m; ``sigma(z) = noise_at_1m * z**2``.
    edge_invalid_prob : float
        Probability that an object pixel on a depth edge (a 4-neighbour invalid or farther by
        more than ``edge_jump_m``) is invalid.
    edge_jump_m : float
        Depth step that counts as an edge between two object pixels.
    shadow_baseline_m : float
        Baseline (m) of the occluding second view, to the camera's +x: pixels it cannot see
        (hidden behind nearer object pixels) are invalid; 0 = off.
    specular_hole_frac : float
        Expected fraction of the object's pixels lost to specular holes per frame.
    specular_hole_radius_px : float
        Radius of one hole (px).
    quantum_m : float
        Depth unit (z16: 0.001 m); 0 = exact.
    """

    noise_at_1m: float = 0.0
    edge_invalid_prob: float = 0.0
    edge_jump_m: float = 0.01
    shadow_baseline_m: float = 0.0
    specular_hole_frac: float = 0.0
    specular_hole_radius_px: float = 1.0
    quantum_m: float = 0.0

    def __post_init__(self) -> None:
        _check(self)
        if self.edge_invalid_prob > 1 or self.specular_hole_frac > 1:
            raise ValueError("probabilities and fractions must lie in [0, 1]")

    @property
    def is_ideal(self) -> bool:
        """True when the model changes nothing."""
        return (
            self.noise_at_1m == 0
            and self.edge_invalid_prob == 0
            and self.shadow_baseline_m == 0
            and self.specular_hole_frac == 0
            and self.quantum_m == 0
        )


@dataclass(frozen=True)
class PlacementErrorModel:
    """Where things really are. Lengths m, angles rad; all standard deviations.

    Attributes
    ----------
    object_xy_m : (float, float)
        Object position error along world x and y, per hand placement (an operator measures
        one axis against a ruler better than the other: the lab's errors differ by direction).
    object_yaw_rad : float
        Object yaw error per hand placement.
    mesh_scale : float
        Relative scale error of the real object against its mesh, one draw per session.
    sensor_xy_m, sensor_z_m, sensor_rot_rad : float
        Sensor repeatability per placement (each time it is moved to a configuration), in the
        sensor's frame (rotation: small angles about its three axes; the lidar's about z only).
    config_xy_m, config_z_m, config_rot_rad : float
        Calibration error of each configuration (where its mount really is), one draw per
        configuration and session.
    """

    object_xy_m: tuple[float, float] = (0.0, 0.0)
    object_yaw_rad: float = 0.0
    mesh_scale: float = 0.0
    sensor_xy_m: float = 0.0
    sensor_z_m: float = 0.0
    sensor_rot_rad: float = 0.0
    config_xy_m: float = 0.0
    config_z_m: float = 0.0
    config_rot_rad: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "object_xy_m", tuple(float(v) for v in self.object_xy_m))
        if len(self.object_xy_m) != 2:
            raise ValueError("object_xy_m must be (std_x, std_y)")
        _check(self)

    @property
    def is_ideal(self) -> bool:
        """True when the model changes nothing."""
        return self == PlacementErrorModel()


@dataclass(frozen=True)
class TwinProfile:
    """One named set of the twin's imperfections."""

    name: str
    lidar: LidarErrorModel = field(default_factory=LidarErrorModel)
    depth: DepthErrorModel = field(default_factory=DepthErrorModel)
    placement: PlacementErrorModel = field(default_factory=PlacementErrorModel)

    @property
    def is_ideal(self) -> bool:
        """True when the profile changes nothing (the readings are today's ideal twin's)."""
        return self.lidar.is_ideal and self.depth.is_ideal and self.placement.is_ideal

    def as_dict(self) -> dict[str, Any]:
        """Plain mapping (JSON / YAML), as reports and dataset bags store it."""
        d = asdict(self)
        d["placement"]["object_xy_m"] = list(self.placement.object_xy_m)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TwinProfile:
        """Inverse of :meth:`as_dict`; unknown keys are an error (a typo must not pass)."""
        known = {"name", "lidar", "depth", "placement"}
        extra = set(d) - known
        if extra:
            raise ValueError(f"unknown twin profile keys {sorted(extra)}")
        parts: dict[str, Any] = {}
        for key, typ in (
            ("lidar", LidarErrorModel),
            ("depth", DepthErrorModel),
            ("placement", PlacementErrorModel),
        ):
            sub = dict(d.get(key) or {})
            names = {f.name for f in fields(typ)}
            bad = set(sub) - names
            if bad:
                raise ValueError(f"unknown {key} parameters {sorted(bad)} (known {sorted(names)})")
            if key == "placement" and "object_xy_m" in sub:
                sub["object_xy_m"] = tuple(sub["object_xy_m"])
            parts[key] = typ(**sub)
        return cls(name=str(d.get("name", "custom")), **parts)

    def with_name(self, name: str) -> TwinProfile:
        """The same errors under another name."""
        return replace(self, name=name)


# The lab profile. Its values reproduce the paper's lab Table I for HOLDER (see
# docs/reproduction.md for the tables and the command). The LDS-01 part is well inside the
# datasheet's limits (the paper's configuration III has a mean error of 0.8 mm, so the per-beam
# error of that unit is about 1 mm); the spread between configurations comes from where each
# configuration's mount really is (config_*), as the paper's I-IV differ by 5x at one distance.
_LAB = TwinProfile(
    name="lab",
    lidar=LidarErrorModel(
        accuracy_near_m=0.0005,
        accuracy_far_frac=0.005,
        precision_near_m=0.0008,
        precision_far_frac=0.003,
        angle_jitter_rad=math.radians(0.1),
        grazing_start_rad=math.radians(75.0),
        grazing_full_rad=math.radians(88.0),
        surface_loss_prob=0.01,
        packet_loss_prob=0.002,
        quantum_m=0.001,
    ),
    depth=DepthErrorModel(
        noise_at_1m=0.004,
        edge_invalid_prob=0.6,
        edge_jump_m=0.01,
        shadow_baseline_m=0.05,
        specular_hole_frac=0.1,
        specular_hole_radius_px=1.0,
        quantum_m=0.001,
    ),
    placement=PlacementErrorModel(
        object_xy_m=(0.0003, 0.0006),
        object_yaw_rad=0.003,
        mesh_scale=0.01,
        sensor_xy_m=0.0005,
        sensor_z_m=0.0005,
        sensor_rot_rad=math.radians(0.1),
        config_xy_m=0.0015,
        config_z_m=0.001,
        config_rot_rad=math.radians(0.1),
    ),
)

_DATASHEET = TwinProfile(
    name="datasheet",
    lidar=LidarErrorModel(
        accuracy_near_m=0.0075,
        accuracy_far_frac=0.025,
        precision_near_m=0.005,
        precision_far_frac=0.0175,
        angle_jitter_rad=math.radians(0.2),
        grazing_start_rad=math.radians(70.0),
        grazing_full_rad=math.radians(85.0),
        surface_loss_prob=0.02,
        packet_loss_prob=0.005,
        quantum_m=0.001,
    ),
    depth=_LAB.depth,
    placement=_LAB.placement,
)

#: The named profiles.
PROFILES: dict[str, TwinProfile] = {
    "ideal": TwinProfile(name="ideal"),
    "lab": _LAB,
    "datasheet": _DATASHEET,
}

#: The default of the node graph's simulation and of ``voa trial``.
DEFAULT_PROFILE = "lab"


def get_profile(profile: str | TwinProfile | dict[str, Any] | None) -> TwinProfile:
    """A profile by name (:data:`PROFILES`), as given, or from its mapping; None = ``ideal``.

    Raises
    ------
    ValueError
        An unknown name (the message lists the known ones).
    """
    if profile is None:
        return PROFILES["ideal"]
    if isinstance(profile, TwinProfile):
        return profile
    if isinstance(profile, dict):
        return TwinProfile.from_dict(profile)
    if profile not in PROFILES:
        raise ValueError(f"unknown twin profile {profile!r}; known: {sorted(PROFILES)}")
    return PROFILES[profile]


# --------------------------------------------------------------------------------------------
# Session draws
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SessionDraw:
    """What one session (seed) fixes: the object's scale and each configuration's offset.

    Attributes
    ----------
    mesh_scale : float
        The real object's size over the mesh's (1.0 = exact).
    config_offsets : (X, 4, 4) float
        ``T_commanded_real`` of each configuration (identity for a perfect calibration).
    """

    mesh_scale: float
    config_offsets: NDArray[np.float64]

    @classmethod
    def draw(cls, profile: TwinProfile, seed: int, n_configs: int, planar: bool) -> SessionDraw:
        """The session's draws (``planar``: the lidar, whose error is in its x-y plane and about
        z; a camera's is in 3-D)."""
        pl = profile.placement
        rng = stream(seed, STREAM_SESSION)
        scale = 1.0 + float(rng.normal(0.0, pl.mesh_scale)) if pl.mesh_scale > 0 else 1.0
        offs = np.empty((max(0, n_configs), 4, 4))
        for x in range(n_configs):
            offs[x] = _offset(
                stream(seed, STREAM_SESSION, 1, x),
                pl.config_xy_m,
                pl.config_z_m,
                pl.config_rot_rad,
                planar,
            )
        return cls(mesh_scale=scale, config_offsets=offs)


def _rotation(rx: float, ry: float, rz: float) -> NDArray[np.float64]:
    cx, sx, cy, sy, cz, sz = (
        math.cos(rx),
        math.sin(rx),
        math.cos(ry),
        math.sin(ry),
        math.cos(rz),
        math.sin(rz),
    )
    r_x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    r_y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    r_z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return r_z @ r_y @ r_x


def _offset(
    rng: np.random.Generator, xy: float, z: float, rot: float, planar: bool
) -> NDArray[np.float64]:
    """A (4, 4) small rigid offset: translation N(0, xy) in x, y and N(0, z) in z, rotation
    N(0, rot) about z (planar) or about each axis."""
    t = np.eye(4)
    if xy == 0 and z == 0 and rot == 0:
        return t
    d = rng.normal(0.0, 1.0, 6)
    t[0, 3], t[1, 3] = xy * d[0], xy * d[1]
    t[2, 3] = 0.0 if planar else z * d[2]
    if planar:
        t[:3, :3] = _rotation(0.0, 0.0, rot * d[5])
    else:
        t[:3, :3] = _rotation(rot * d[3], rot * d[4], rot * d[5])
    return t


def perturb_sensor_pose(
    t_world_sensor: ArrayLike,
    profile: TwinProfile,
    session: SessionDraw | None,
    config: int,
    rng: np.random.Generator | None,
    planar: bool,
) -> NDArray[np.float64]:
    """Where the sensor really is when commanded to ``t_world_sensor`` (configuration
    ``config``; -1 for a pose outside the configuration set, which has no calibration offset):
    the configuration's session offset, then this placement's repeatability error, both in the
    sensor's own frame. (4, 4) float."""
    t = np.array(t_world_sensor, dtype=np.float64)
    if session is not None and 0 <= config < len(session.config_offsets):
        t = t @ session.config_offsets[config]
    pl = profile.placement
    if rng is not None and (pl.sensor_xy_m or pl.sensor_z_m or pl.sensor_rot_rad):
        t = t @ _offset(rng, pl.sensor_xy_m, pl.sensor_z_m, pl.sensor_rot_rad, planar)
    return t


def perturb_object_pose(
    t_world_object: ArrayLike, profile: TwinProfile, rng: np.random.Generator
) -> tuple[NDArray[np.float64], tuple[float, float, float]]:
    """A hand placement of the object meant to be at ``t_world_object``: offsets
    ``(dx, dy, dyaw)`` (world x, y; yaw about the object's own vertical axis through its
    position), and the (4, 4) pose where it really is."""
    pl = profile.placement
    t = np.array(t_world_object, dtype=np.float64)
    sx, sy = pl.object_xy_m
    d = rng.normal(0.0, 1.0, 3)
    dx, dy, dyaw = sx * d[0], sy * d[1], pl.object_yaw_rad * d[2]
    if dx == 0 and dy == 0 and dyaw == 0:
        return t, (0.0, 0.0, 0.0)
    rz = np.eye(4)
    rz[:3, :3] = _rotation(0.0, 0.0, dyaw)
    to0, back = np.eye(4), np.eye(4)
    to0[:2, 3] = -t[:2, 3]
    back[:2, 3] = t[:2, 3] + (dx, dy)
    return back @ rz @ to0 @ t, (float(dx), float(dy), float(dyaw))


def scaled_pose(
    t_world_object: ArrayLike, vertices: ArrayLike, scale: float
) -> NDArray[np.float64]:
    """The pose of the object scaled by ``scale`` about its own origin that rests where the
    mesh at ``t_world_object`` rests: same x, y and orientation, lowest point at the same height.

    Parameters
    ----------
    vertices : (V, 3) float
        The mesh's vertices in the object frame (m).
    """
    t = np.array(t_world_object, dtype=np.float64)
    if scale == 1.0:
        return t
    v = np.asarray(vertices, dtype=np.float64)
    z = v @ t[2, :3]
    t[2, 3] += float(z.min()) * (1.0 - scale)
    return t


def scaled_object(mesh: Any, parts: Any, scale: float) -> tuple[Any, Any]:
    """The real object's mesh and convex parts (vertices scaled about the object origin);
    the inputs themselves when ``scale`` is 1."""
    if scale == 1.0:
        return mesh, parts
    m = mesh.copy()
    m.apply_scale(scale)
    if parts is not None:
        parts = tuple((np.asarray(v, dtype=np.float64) * scale, f) for v, f in parts)
    return m, parts


# --------------------------------------------------------------------------------------------
# Lidar
# --------------------------------------------------------------------------------------------
def lidar_beam_angles_jittered(
    angles: NDArray[np.float64], model: LidarErrorModel, rng: np.random.Generator
) -> NDArray[np.float64]:
    """The beams' true angles (rad) of one revolution: each packet of
    :data:`LDS01_BEAMS_PER_PACKET` consecutive beams shifted by one N(0, angle_jitter) offset."""
    if model.angle_jitter_rad == 0:
        return angles
    n = angles.shape[0]
    n_packets = -(-n // LDS01_BEAMS_PER_PACKET)
    off = rng.normal(0.0, model.angle_jitter_rad, n_packets)
    return angles + np.repeat(off, LDS01_BEAMS_PER_PACKET)[:n]


def lidar_incidence(
    angles: NDArray[np.float64], dist: NDArray[np.float64], geom: NDArray[np.int32]
) -> NDArray[np.float64]:
    """Incidence angle (rad, 0 = head-on, pi/2 = grazing) of each hit, from the surface tangent
    that the neighbouring hits on the same geom span in the scan plane; NaN where no hit or no
    neighbour on the same geom (an isolated hit has no measurable tangent).

    Parameters
    ----------
    angles : (B,) float
        Beam angles in the laser frame (rad).
    dist : (B,) float
        Hit distance (m), < 0 where no hit.
    geom : (B,) int
        Hit geom id (-1 where no hit).
    """
    hit = dist >= 0
    px, py = dist * np.cos(angles), dist * np.sin(angles)
    nxt = np.roll(np.arange(dist.shape[0]), -1)
    prv = np.roll(np.arange(dist.shape[0]), 1)
    ok_n = hit & hit[nxt] & (geom == geom[nxt])
    ok_p = hit & hit[prv] & (geom == geom[prv])
    ax = np.where(ok_n, px[nxt], px) - np.where(ok_p, px[prv], px)
    ay = np.where(ok_n, py[nxt], py) - np.where(ok_p, py[prv], py)
    norm = np.hypot(ax, ay)
    good = (ok_n | ok_p) & (norm > 0)
    ux, uy = np.cos(angles), np.sin(angles)
    with np.errstate(invalid="ignore", divide="ignore"):
        # |u x t| = cos(incidence from the normal) for unit u and t
        cos_inc = np.abs(ux * ay - uy * ax) / norm
    inc = np.arccos(np.clip(cos_inc, 0.0, 1.0))
    return np.where(good, inc, np.nan)


def apply_lidar_range_errors(
    dist: NDArray[np.float64],
    hit: NDArray[np.bool_],
    on_object: NDArray[np.bool_],
    incidence: NDArray[np.float64] | None,
    model: LidarErrorModel,
    rng: np.random.Generator,
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]]:
    """One reading's range errors and lost returns, before the range limits are applied.

    Parameters
    ----------
    dist : (B,) float
        Exact hit distances (m; any value where not ``hit``).
    hit, on_object : (B,) bool
        A surface was hit; it is the object's.
    incidence : (B,) float or None
        Incidence angles (rad, NaN unknown) for the grazing loss.

    Returns
    -------
    ranges : (B,) float
        Measured ranges (m) where still a return.
    returned : (B,) bool
        Beams that still have a return (lost returns become no return).
    lost_packet : (B,) bool
        Beams of lost packets (not measured: NaN).
    """
    b = dist.shape[0]
    r = np.where(hit, dist, 0.0).astype(np.float64)
    returned = hit.copy()
    # draw order fixed: bias, noise, grazing, surface, packets (one call each, whole arrays)
    bias = rng.normal(0.0, 1.0)
    noise = rng.normal(0.0, 1.0, b)
    u_graze = rng.random(b)
    u_surface = rng.random(b)
    n_packets = -(-b // LDS01_BEAMS_PER_PACKET)
    u_packet = rng.random(n_packets)
    r = r + bias * model.bias_std(r) + noise * model.noise_std(r)
    if incidence is not None and model.grazing_start_rad < math.pi / 2:
        span = max(model.grazing_full_rad - model.grazing_start_rad, 1e-12)
        inc = np.nan_to_num(incidence, nan=0.0)
        p_loss = np.clip((inc - model.grazing_start_rad) / span, 0.0, 1.0)
        returned &= ~(u_graze < p_loss)
    if model.surface_loss_prob > 0:
        returned &= ~(on_object & (u_surface < model.surface_loss_prob))
    if model.quantum_m > 0:
        r = np.round(r / model.quantum_m) * model.quantum_m
    lost = np.repeat(u_packet < model.packet_loss_prob, LDS01_BEAMS_PER_PACKET)[:b]
    return r, returned, lost


# --------------------------------------------------------------------------------------------
# Depth
# --------------------------------------------------------------------------------------------
def _edge_pixels(depth: NDArray[np.float32], valid: NDArray[np.bool_], jump: float) -> Any:
    """Valid pixels with a 4-neighbour that is invalid or farther by more than ``jump``."""
    h, w = depth.shape
    pad_v = np.zeros((h + 2, w + 2), dtype=bool)
    pad_v[1:-1, 1:-1] = valid
    pad_d = np.zeros((h + 2, w + 2), dtype=np.float64)
    pad_d[1:-1, 1:-1] = depth
    edge = np.zeros((h, w), dtype=bool)
    for dy, dx in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        nv = pad_v[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]
        nd = pad_d[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]
        edge |= ~nv | (nd - depth > jump)
    return edge & valid


def _shadowed(
    depth: NDArray[np.float32], valid: NDArray[np.bool_], fx: float, baseline: float
) -> NDArray[np.bool_]:
    """Pixels the second view (``baseline`` m to the camera's +x) cannot see: a pixel at column
    ``u`` and depth ``z`` lands at ``u - fx b / z`` there, and is hidden when a pixel to its
    right lands at or left of it (that pixel is nearer). Row-wise reverse running minimum."""
    h, w = depth.shape
    u = np.arange(w, dtype=np.float64)[None, :]
    with np.errstate(divide="ignore"):
        disp = np.where(valid, fx * baseline / np.where(valid, depth, 1.0), 0.0)
    xr = np.where(valid, u - disp, np.inf)
    # minimum over the columns strictly to the right
    rev = np.minimum.accumulate(xr[:, ::-1], axis=1)[:, ::-1]
    right_min = np.concatenate([rev[:, 1:], np.full((h, 1), np.inf)], axis=1)
    return valid & (right_min <= xr - 0.5)


def apply_depth_errors(
    depth: NDArray[np.float32],
    model: DepthErrorModel,
    rng: np.random.Generator,
    fx: float,
) -> NDArray[np.float32]:
    """One frame's depth errors: shadow, edge pixels, specular holes, noise, quantisation.

    Parameters
    ----------
    depth : (H, W) float32
        Exact z-depth (m), 0 = no surface.
    fx : float
        Focal length (px) of the image, for the shadow's disparity.

    Returns
    -------
    (H, W) float32, 0 = invalid.
    """
    d = np.array(depth, dtype=np.float32)
    valid = d > 0
    h, w = d.shape
    u_edge = rng.random((h, w))
    noise = rng.normal(0.0, 1.0, (h, w))
    n_obj = int(valid.sum())
    lost = np.zeros((h, w), dtype=bool)
    if model.shadow_baseline_m > 0:
        lost |= _shadowed(d, valid, fx, model.shadow_baseline_m)
    if model.edge_invalid_prob > 0:
        lost |= _edge_pixels(d, valid, model.edge_jump_m) & (u_edge < model.edge_invalid_prob)
    if model.specular_hole_frac > 0 and n_obj > 0:
        rad = model.specular_hole_radius_px
        disc = math.pi * rad * rad
        n_holes = int(rng.poisson(model.specular_hole_frac * n_obj / max(disc, 1.0)))
        if n_holes:
            vy, vx = np.nonzero(valid)
            pick = rng.integers(0, n_obj, n_holes)
            yy, xx = np.mgrid[0:h, 0:w]
            for cy, cx in zip(vy[pick], vx[pick]):
                lost |= (yy - cy) ** 2 + (xx - cx) ** 2 <= rad * rad
    out = d.astype(np.float64)
    if model.noise_at_1m > 0:
        out = out + noise * model.noise_at_1m * out * out
    if model.quantum_m > 0:
        out = np.round(out / model.quantum_m) * model.quantum_m
    keep = valid & ~lost & (out > 0)
    return np.where(keep, out, 0.0).astype(np.float32)
