"""What the renderer draws: insect shapes, pose trajectories, and a kinematic stand-in flight.

The renderer takes two things, which a simulator run provides as arrays over time:

- `InsectShapes` (static, per insect): body semi-axes, wing hinges, wing planforms.
- `Trajectory` (per frame): centre-of-mass positions, body quaternions and the
  body->wing rotation matrix of every wing.

Wing order: pair p gives wing 2p (left) and 2p + 1 (right). A wing matrix's rows are
the wing's x (toward the leading edge), y (span, root to tip) and z (normal) axes
written in the body frame (WABBIT convention): left wing = Ry(rotation) Rz(deviation)
Rx(stroke) Ry(stroke_plane), right wing = Ry(-rotation) Rz(deviation) Rx(-stroke) Rx(pi)
Ry(stroke_plane), with passive Rx, Ry, Rz (`wing_matrix`).

Until the physics core drives the insects, `straight_flight` flies them open-loop: a
straight line at constant speed from the spawn region toward the first goal, the body
pitched by the species' body angle, both wings beating the species' baseline wingbeat;
an insect that touches an obstacle or the ground stops there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from taichi_insect.physics.species import body_semi_axes_m

MAX_WINGS = 4
EDGE_STATIONS = 16


def rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, s], [0, -s, c]])


def ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])


def wing_matrix(stroke, deviation, rotation, stroke_plane, right: bool) -> np.ndarray:
    """(3, 3) body->wing matrix of one wing (angles in rad, WABBIT passive rotations)."""
    if right:
        return ry(-rotation) @ rz(deviation) @ rx(-stroke) @ rx(math.pi) @ ry(stroke_plane)
    return ry(rotation) @ rz(deviation) @ rx(stroke) @ ry(stroke_plane)


@dataclass
class InsectShapes:
    """Drawing geometry of N insects (body frame, metres, relative to the centre of mass).

    semi_axes_m: (N, 3) body ellipsoid semi-axes along body x, y, z.
    hinge_m: (N, MAX_WINGS, 3) wing hinge positions.
    wing_span_m: (N, MAX_WINGS, 2) root and tip along the wing's y axis; tip <= root
        marks an absent wing.
    wing_edges_m: (N, MAX_WINGS, EDGE_STATIONS, 2) leading- and trailing-edge x (wing
        frame) at stations evenly spaced from root to tip.
    camera_mount_m: (N, 3) the head, +x half a body length.
    """

    semi_axes_m: np.ndarray
    hinge_m: np.ndarray
    wing_span_m: np.ndarray
    wing_edges_m: np.ndarray
    camera_mount_m: np.ndarray

    @property
    def n(self) -> int:
        return len(self.semi_axes_m)

    @classmethod
    def from_species(cls, species, n: int) -> InsectShapes:
        axes = body_semi_axes_m(species)
        hinge = np.zeros((MAX_WINGS, 3))
        span = np.zeros((MAX_WINGS, 2))
        edges = np.zeros((MAX_WINGS, EDGE_STATIONS, 2))
        for p, pair in enumerate(species.wing_pairs):
            pf = pair.planform
            r = np.linspace(pf.root, pf.tip, EDGE_STATIONS)
            x_le, x_te = pf.edges(r)
            for side in (0, 1):
                k = 2 * p + side
                hinge[k] = pair.hinge_left_m * np.array([1.0, -1.0 if side else 1.0, 1.0])
                span[k] = [pf.root, pf.tip]
                edges[k, :, 0], edges[k, :, 1] = x_le, x_te
        tile = lambda a: np.repeat(a[None], n, axis=0)  # noqa: E731
        return cls(tile(axes), tile(hinge), tile(span), tile(edges), tile(np.array([axes[0], 0.0, 0.0])))

    @classmethod
    def concat(cls, parts) -> InsectShapes:
        """The insects of several InsectShapes, in order (for example one per species)."""
        return cls(*(np.concatenate([getattr(p, k) for p in parts]) for k in
                     ("semi_axes_m", "hinge_m", "wing_span_m", "wing_edges_m", "camera_mount_m")))


@dataclass
class Trajectory:
    """Poses of N insects over T frames (world frame, SI units).

    time_s: (T,) frame times (s). position_m: (T, N, 3) centre of mass (m).
    quaternion: (T, N, 4) body->world (w, x, y, z), unit. wing_rotation:
    (T, N, MAX_WINGS, 3, 3) body->wing matrices (rows = wing axes in body coordinates).
    contact: (T, N) bool, touching the scene (optional, False when unknown).
    """

    time_s: np.ndarray
    position_m: np.ndarray
    quaternion: np.ndarray
    wing_rotation: np.ndarray
    contact: np.ndarray | None = None

    def __post_init__(self):
        t, n = self.position_m.shape[:2]
        if self.time_s.shape != (t,) or self.quaternion.shape != (t, n, 4):
            raise ValueError("trajectory arrays disagree on (T, N)")
        if self.wing_rotation.shape != (t, n, MAX_WINGS, 3, 3):
            raise ValueError(f"wing_rotation must be (T, N, {MAX_WINGS}, 3, 3)")
        if self.contact is None:
            self.contact = np.zeros((t, n), bool)

    @property
    def n_frames(self) -> int:
        return len(self.time_s)

    def pose(self, k: int) -> np.ndarray:
        """(N, 7) [px, py, pz, qw, qx, qy, qz] of frame k."""
        return np.concatenate([self.position_m[k], self.quaternion[k]], axis=1)


FLIGHT_FORMAT = "taichi_insect.flight.v1"


def save_flight(path, shapes: InsectShapes, traj: Trajectory, scene_name: str = "") -> str:
    """Write a flight (its shapes and trajectory, SI units as documented above) to an .npz file,
    atomically; `load_flight` reads it back (`export-flight --trajectory`)."""
    from taichi_insect.atomic import write_atomically

    def write(fh):
        np.savez_compressed(fh, format=np.array(FLIGHT_FORMAT), scene=np.array(scene_name),
                            semi_axes_m=shapes.semi_axes_m, hinge_m=shapes.hinge_m,
                            wing_span_m=shapes.wing_span_m, wing_edges_m=shapes.wing_edges_m,
                            camera_mount_m=shapes.camera_mount_m,
                            time_s=traj.time_s, position_m=traj.position_m, quaternion=traj.quaternion,
                            wing_rotation=traj.wing_rotation, contact=traj.contact)
    return str(write_atomically(path, write, binary=True))


def load_flight(path):
    """(InsectShapes, Trajectory, scene name) of a flight file; a bad file raises DataFileError."""
    from taichi_insect.errors import DataFileError

    try:
        with np.load(path, allow_pickle=False) as d:
            if str(d["format"]) != FLIGHT_FORMAT:
                raise DataFileError(path, "format", f"expected {FLIGHT_FORMAT!r}")
            shapes = InsectShapes(d["semi_axes_m"], d["hinge_m"], d["wing_span_m"], d["wing_edges_m"],
                                  d["camera_mount_m"])
            traj = Trajectory(d["time_s"], d["position_m"], d["quaternion"], d["wing_rotation"], d["contact"])
            scene = str(d["scene"])
    except DataFileError:
        raise
    except (OSError, KeyError, ValueError) as exc:
        raise DataFileError(path, None, f"not a readable flight file: {type(exc).__name__}: {exc}") from None
    for name in ("position_m", "quaternion", "wing_rotation"):
        if not np.isfinite(getattr(traj, name)).all():
            raise DataFileError(path, name, "holds NaN or infinite values; allowed: finite numbers")
    return shapes, traj, scene


def heading_quaternion(yaw: float, pitch: float) -> np.ndarray:
    """(4,) quaternion of yaw about world z, then the nose raised by pitch (rad)."""
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(-pitch / 2), math.sin(-pitch / 2)
    return np.array([cy * cp, -sy * sp, cy * sp, sy * cp])


def baseline_wing_matrices(species, phase: np.ndarray) -> np.ndarray:
    """(..., MAX_WINGS, 3, 3) wing matrices at wingbeat phases (...,) of the baseline cycle."""
    out = np.tile(np.eye(3), phase.shape + (MAX_WINGS, 1, 1))
    for p, pair in enumerate(species.wing_pairs):
        angles = [pair.stroke(phase), pair.deviation(phase), pair.rotation(phase)]
        for idx in np.ndindex(phase.shape):
            s, d, r = (float(a[idx]) for a in angles)
            out[idx + (2 * p,)] = wing_matrix(s, d, r, pair.stroke_plane_rad, right=False)
            out[idx + (2 * p + 1,)] = wing_matrix(s, d, r, pair.stroke_plane_rad, right=True)
    return out


def straight_flight(scene, species, n: int, seconds: float, fps: float, seed: int = 0,
                    speed_m_s: float | None = None, stop_on_contact: bool = True):
    """Open-loop stand-in: (InsectShapes, Trajectory) of n insects flying straight.

    Start: uniform in the scene's spawn boxes (seeded); heading: toward the first goal
    (else +x); speed: the middle of the species' speed range unless given.
    """
    rng = np.random.default_rng(seed)
    shapes = InsectShapes.from_species(species, n)
    frames = max(int(round(seconds * fps)), 1)
    time = np.arange(frames) / fps
    start = scene.sample_spawn(n, rng)
    goal = scene.goals[0, :3] if len(scene.goals) else start + np.array([1.0, 0.0, 0.0])
    heading = goal - start
    heading[:, 2] = 0.0
    heading /= np.maximum(np.linalg.norm(heading, axis=1, keepdims=True), 1e-12)
    speed = float(np.mean(species.statistics["speed_range_m_s"])) if speed_m_s is None else speed_m_s
    quat = np.stack([heading_quaternion(math.atan2(h[1], h[0]), species.body_pitch_rad) for h in heading])
    phase0 = rng.uniform(0.0, 1.0, n)
    pos = np.zeros((frames, n, 3))
    contact = np.zeros((frames, n), bool)
    collider = None
    if stop_on_contact:
        from taichi_insect.scenes.collision import SceneCollider

        collider = SceneCollider(scene, shapes.semi_axes_m, n, margin_m=0.0)
    p = start.copy()
    stopped = np.zeros(n, bool)
    for k in range(frames):
        if collider is not None:
            hit = collider.check(p, quat).contact.cpu().numpy()
            stopped |= hit
            contact[k] = stopped
        pos[k] = p
        p = p + np.where(stopped[:, None], 0.0, speed * heading / fps)
    phase = phase0[None, :] + species.baseline_frequency_hz * time[:, None]
    phase = np.where(contact, phase[np.argmax(contact, axis=0), np.arange(n)][None, :], phase)
    wings = baseline_wing_matrices(species, phase)
    return shapes, Trajectory(time, pos, np.repeat(quat[None], frames, axis=0), wings, contact)
