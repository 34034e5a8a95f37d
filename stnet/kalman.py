"""A constant-velocity Kalman filter in 3D (world metres), and the measurement of a camera ray plus depth.

State x = (position (3,) m, velocity (3,) m/s), covariance P (6, 6). Motion: constant velocity driven by
white acceleration noise of spectral density q (m^2/s^3) on each axis (the continuous white-noise
acceleration model), so over dt seconds

    F = [[I, dt I], [0, I]],   Q = q [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]].

Two measurements feed it. The camera's: the tracked point lies on the ray through the tracked pixel,
measured by its two components across the ray, each as good as the pixel (sigma_px pixels, times depth
/ focal length in metres). The audio's, when the speaker is heard: the GCF peak next to the ray, a 3D
point of isotropic error sigma_audio metres, larger for a weak peak (`KalmanNoise.audio_sigma`). Without
it (a silent speaker) the filter keeps its predicted position along the ray: the fallback to the
smoothed track.

The default noise levels are `TRAINED`, tuned on the training split (see docs/tracker.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fields import real_field


@dataclass(frozen=True)
class KalmanNoise:
    """Noise levels of the 3D track.

    accel: white-acceleration spectral density q, m^2/s^3 (sqrt(q dt) is the velocity change per step).
    sigma_px: error of the tracked pixel across the ray, pixels. sigma_audio: error of a trusted audio
    peak, metres (each axis), at confidence full_confidence and above. min_confidence: audio peaks below
    this `RayDepth.confidence` are not trusted (the speaker is taken as silent); between the two the
    error grows as (full_confidence / confidence)^2 (`audio_sigma`), and such a weak point is not used
    where its squared Mahalanobis distance from the track exceeds audio_gate (the chi-square value of 3
    degrees of freedom exceeded with probability 1 %). init_speed: standard deviation of
    the initial velocity, m/s. max_speed: speeds above it (m/s) are cut to it (people walk at up to
    1.5). restart_m: a 3D track farther than this from the camera ray (the image track jumped) starts
    again on the ray.
    """

    accel: float = 0.1
    sigma_px: float = 8.0
    sigma_audio: float = 0.03
    min_confidence: float = 2.0
    full_confidence: float = 6.0
    audio_gate: float = 11.34
    init_speed: float = 0.5
    max_speed: float = 2.0
    restart_m: float = 0.3

    def __post_init__(self) -> None:
        for name in ("accel", "sigma_px", "sigma_audio", "init_speed", "max_speed", "restart_m", "audio_gate"):
            real_field(getattr(self, name), f"KalmanNoise.{name}", 0.0, ends="(]")
        real_field(self.min_confidence, "KalmanNoise.min_confidence", 0.0)
        real_field(self.full_confidence, "KalmanNoise.full_confidence", max(self.min_confidence, 1e-9))

    def audio_sigma(self, confidence: float) -> float:
        """Error (m, each axis) of a trusted audio peak of `confidence`: sigma_audio, times
        (full_confidence / confidence)^2 below full_confidence."""
        return self.sigma_audio * max(1.0, self.full_confidence / max(confidence, 1e-9)) ** 2


TRAINED = KalmanNoise()
"""The tuned noise levels (training split only: the motion and error levels on its scenes, the two
confidences on its validation walkers; docs/tracker.md has the searches and their numbers)."""


class ConstantVelocityKalman:
    """Kalman filter of one 3D point: `predict(dt)`, then `update(z, H, R)` with a linear measurement
    z = H x[:3] + noise (R). Call `start` first (or let the first `update` start it, with a zero velocity
    of standard deviation `noise.init_speed`)."""

    def __init__(self, noise: KalmanNoise = TRAINED) -> None:
        self.noise = noise
        self.x: np.ndarray | None = None  # (6,)
        self.P: np.ndarray | None = None  # (6, 6)

    @property
    def position(self) -> np.ndarray:
        """(3,) metres; raises before the filter is started."""
        if self.x is None:
            raise RuntimeError("position: the filter has not been started")
        return self.x[:3].copy()

    def start(self, position: np.ndarray, covariance: np.ndarray) -> None:
        """Start at `position` (3,) m with position covariance (3, 3) m^2 and zero velocity."""
        self.x = np.concatenate([np.asarray(position, dtype=float).reshape(3), np.zeros(3)])
        self.P = np.zeros((6, 6))
        self.P[:3, :3] = covariance
        self.P[3:, 3:] = np.eye(3) * self.noise.init_speed**2

    def predict(self, dt: float) -> None:
        """Advance the state by dt >= 0 seconds."""
        if self.x is None or self.P is None:
            return
        if not dt >= 0:
            raise ValueError(f"dt: expected >= 0 seconds, got {dt!r}")
        F, Q = transition(dt, self.noise.accel)
        self.x = F @ self.x
        self.P = F @ self.P @ F.T + Q

    def diffuse(self, dt: float, accel: float) -> None:
        """Add the process noise of a further white acceleration `accel` m^2/s^3 over dt >= 0 seconds to the
        covariance: `predict(dt)` then `diffuse(dt, a)` equals predicting with noise.accel + a."""
        if self.P is None:
            return
        self.P = self.P + transition(dt, accel)[1]

    def confine(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """Keep the position inside the box [lo, hi] (3,) m, a coordinate outside clipped to it and its
        velocity set to 0, and the speed at most `noise.max_speed` (a silent speaker's track must not
        coast away)."""
        if self.x is None:
            return
        out = (self.x[:3] < lo) | (self.x[:3] > hi)
        self.x[:3] = np.clip(self.x[:3], lo, hi)
        self.x[3:][out] = 0.0
        speed = float(np.linalg.norm(self.x[3:]))
        if speed > self.noise.max_speed:
            self.x[3:] *= self.noise.max_speed / speed

    def hold(self) -> None:
        """Set the velocity to 0 (its covariance kept): the point stays where it is until measured again."""
        if self.x is not None:
            self.x[3:] = 0.0

    def distance2(self, z: np.ndarray, H: np.ndarray, R: np.ndarray) -> float:
        """Squared Mahalanobis distance of measurement z (k,) = H (k, 3) position + noise (R (k, k)) from
        the filter's prediction: v^T S^-1 v, v = z - H x, S = H P H^T + R (chi-square, k degrees of
        freedom, for a measurement the model explains)."""
        _, v, S = self._innovation(z, H, R, "distance2")
        return float(v @ np.linalg.solve(S, v))

    def update(self, z: np.ndarray, H: np.ndarray, R: np.ndarray) -> None:
        """Measurement z (k,) = H (k, 3) position + noise of covariance R (k, k)."""
        Hx, v, S = self._innovation(z, H, R, "update")
        K = np.linalg.solve(S, Hx @ self.P).T  # P H^T S^-1 (S and P symmetric)
        self.x = self.x + K @ v
        I_KH = np.eye(6) - K @ Hx
        self.P = I_KH @ self.P @ I_KH.T + K @ R @ K.T  # Joseph form: stays symmetric positive definite

    def _innovation(self, z: np.ndarray, H: np.ndarray, R: np.ndarray,
                    caller: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(H padded to the state (k, 6), innovation v = z - H x (k,), its covariance S = H P H^T + R)."""
        if self.x is None or self.P is None:
            raise RuntimeError(f"{caller}: start the filter first")
        Hx = np.hstack([H, np.zeros_like(H)])
        return Hx, z - Hx @ self.x, Hx @ self.P @ Hx.T + R


def transition(dt: float, accel: float) -> tuple[np.ndarray, np.ndarray]:
    """F (6, 6) and Q (6, 6) of the constant-velocity model over dt seconds (module docstring)."""
    eye = np.eye(3)
    F = np.block([[eye, dt * eye], [np.zeros((3, 3)), eye]])
    Q = accel * np.block([[dt**3 / 3 * eye, dt**2 / 2 * eye], [dt**2 / 2 * eye, dt * eye]])
    return F, Q


def ray_measurement(origin: np.ndarray, direction: np.ndarray, depth: float, focal_px: float,
                    sigma_px: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(z (2,), H (2, 3), R (2, 2)) of a point seen on the ray origin + d direction (world metres; the
    direction per metre of camera depth), near camera depth `depth` m: its two components across the ray,
    each of error sigma_px depth / focal_px metres (z and H do not depend on the depth)."""
    across = _orthonormal_complement(direction / np.linalg.norm(direction))  # (2, 3)
    sigma = sigma_px * depth / focal_px  # the pixel error at that depth
    return across @ origin, across, np.eye(2) * sigma**2


def _orthonormal_complement(v: np.ndarray) -> np.ndarray:
    """Two unit vectors (2, 3) orthogonal to the unit vector v and to each other."""
    seed = np.eye(3)[int(np.argmin(np.abs(v)))]
    a = np.cross(v, seed)
    a /= np.linalg.norm(a)
    return np.stack([a, np.cross(v, a)])
