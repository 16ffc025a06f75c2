"""Human-like wrist-movement patterns: the stand-in for the paper's 200 HandoverSim patterns.

The paper extracts 200 normalised per-axis wrist movement patterns from real human handovers
(HandoverSim) plus the distribution of wrist rotation change per axis. That data cannot be
downloaded here, so the patterns are synthesised from models of human reaching:

* the primary movement is a minimum-jerk profile (Flash & Hogan 1985), whose speed is bell-shaped;
  its clock is warped by a Beta CDF so the speed peak moves off-centre (reach-to-grasp movements
  peak early, at ~35-50 % of the movement, with a long deceleration; Marteniuk et al. 1987);
* the primary often under- or overshoots and is finished by one or two overlapping, smaller
  minimum-jerk corrective sub-movements (stochastic optimised sub-movement model, Meyer et al.
  1988);
* some patterns hesitate (the approach stalls before the final approach) or approach fast and then
  slow down for a long final approach;
* each axis gets slightly different onset/end timing and amplitude split (so the 3-D path curves),
  a small zero-net lateral bump, and one axis may overshoot a little before settling.

Normalisation convention (the paper normalises each axis by its range): ``pattern[k, a]`` is the
fraction of axis ``a``'s displacement done at policy tick ``k``, i.e.
``position_a(k) = start_a + pattern[k, a] * (end_a - start_a)``. Every pattern is exactly 0 at tick 0
and exactly 1 at the last tick; in between it may leave [0, 1] slightly (overshoot / bump).
Patterns have ``NUM_TICKS = 51`` rows: the 50 policy steps of 25 ms, tick 0 = start, tick 50 = end.

Rotation change (the paper's ``delta_a``): per-axis (roll, pitch, yaw) change in radians from the
initial to the final wrist orientation. Magnitudes are log-normal (medians 30 deg roll, 22 deg pitch,
18 deg yaw; roll is the forearm's pronation/supination, which varies most in reaching), so most
lie in 10-60 deg; clipped to [1, 90] deg; the sign is random.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.special import betainc

FORMAT_VERSION = 1
NUM_STEPS = 50
NUM_TICKS = NUM_STEPS + 1
POLICY_DT = 0.025
KINDS = ("smooth", "corrective", "hesitant", "approach_slowdown")
KIND_PROBABILITIES = (0.25, 0.35, 0.2, 0.2)
DEFAULT_PATTERN_FILE = Path(__file__).resolve().parent / "data" / f"patterns_v{FORMAT_VERSION}.npz"

_ROTATION_MEDIAN_DEG = np.array([30.0, 22.0, 18.0])  # roll, pitch, yaw
_ROTATION_LOG_SIGMA = 0.5
_ROTATION_CLIP_DEG = (1.0, 90.0)


@dataclass(frozen=True)
class PatternSet:
    """Normalised wrist patterns split for training / testing, plus rotation-change samples.

    ``train`` (n_train, 51, 3) and ``test`` (n_test, 51, 3) follow the module's normalisation
    convention; ``rotation_change`` (m, 3) holds per-axis (roll, pitch, yaw) changes in radians.
    """

    train: np.ndarray
    test: np.ndarray
    rotation_change: np.ndarray
    seed: int = 0

    def __post_init__(self):
        for name in ("train", "test", "rotation_change"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        _validate_patterns("train", self.train)
        _validate_patterns("test", self.test)
        _validate_rotation_change("rotation_change", self.rotation_change)
        if self.train.shape[1] != self.test.shape[1]:
            raise ValueError(
                f"train and test must have the same number of ticks, got {self.train.shape[1]} "
                f"and {self.test.shape[1]}"
            )

    def split(self, name: str) -> np.ndarray:
        """Patterns of split ``"train"`` or ``"test"``."""
        if name not in ("train", "test"):
            raise ValueError(f"split must be 'train' or 'test', got {name!r}")
        return self.train if name == "train" else self.test

    def save(self, path) -> Path:
        """Write an ``.npz`` file (format version ``FORMAT_VERSION``); returns the path."""
        path = Path(path)
        if path.suffix != ".npz":
            raise ValueError(f"pattern file must end in .npz, got {path}")
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(
            path,
            format_version=np.int64(FORMAT_VERSION),
            seed=np.int64(self.seed),
            train=self.train,
            test=self.test,
            rotation_change=self.rotation_change,
        )
        return path

    @classmethod
    def load(cls, path) -> "PatternSet":
        """Read and validate a file written by :meth:`save`; errors name the bad field."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(
                f"no pattern file at {path}; create one with "
                f"`python -m graspgf_drake.trajectories generate --out {path}`"
            )
        try:
            data = np.load(path, allow_pickle=False)
        except Exception as exc:  # zip / header corruption
            raise ValueError(f"{path} is not a readable .npz pattern file: {exc}") from exc
        with data:
            fields = {}
            for key in ("format_version", "seed", "train", "test", "rotation_change"):
                if key not in data.files:
                    raise ValueError(f"{path}: missing field {key!r}")
                try:
                    fields[key] = data[key]
                except Exception as exc:
                    raise ValueError(f"{path}: field {key!r} cannot be read: {exc}") from exc
        version = fields["format_version"]
        if version.shape != () or int(version) != FORMAT_VERSION:
            raise ValueError(
                f"{path}: field 'format_version' is {version!r}, expected {FORMAT_VERSION}"
            )
        try:
            return cls(
                train=fields["train"],
                test=fields["test"],
                rotation_change=fields["rotation_change"],
                seed=int(fields["seed"]),
            )
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc


def load_default_patterns() -> PatternSet:
    """The committed pattern set (``DEFAULT_PATTERN_FILE``, seed 0)."""
    return PatternSet.load(DEFAULT_PATTERN_FILE)


def _validate_patterns(name: str, arr: np.ndarray) -> None:
    if arr.ndim != 3 or arr.shape[0] < 1 or arr.shape[1] < 2 or arr.shape[2] != 3:
        raise ValueError(f"field {name!r} must have shape (n, ticks, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"field {name!r} contains non-finite values")
    if np.any(arr[:, 0, :] != 0.0) or np.any(arr[:, -1, :] != 1.0):
        raise ValueError(f"field {name!r}: every pattern must be exactly 0 at tick 0 and 1 at the end")
    if np.any(np.abs(arr) > 3.0):
        raise ValueError(f"field {name!r}: values beyond +-3 are not a normalised pattern")


def _validate_rotation_change(name: str, arr: np.ndarray) -> None:
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] != 3:
        raise ValueError(f"field {name!r} must have shape (m, 3) [roll, pitch, yaw], got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"field {name!r} contains non-finite values")
    if np.any(np.abs(arr) > np.pi):
        raise ValueError(f"field {name!r}: rotation changes must be within +-pi rad")


# --------------------------------------------------------------------------------------------
# Profile primitives (normalised time u in [0, 1] over the episode window).


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """Flash-Hogan minimum-jerk position profile 10t^3 - 15t^4 + 6t^5 on clipped ``tau``."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))


def _submovement(u, onset, duration, amplitude, warp=(1.0, 1.0)):
    """One minimum-jerk sub-movement; ``warp=(a, b)`` warps its clock by the Beta(a, b) CDF."""
    tau = np.clip((u - onset) / duration, 0.0, 1.0)
    if warp != (1.0, 1.0):
        tau = betainc(warp[0], warp[1], tau)
    return amplitude * minimum_jerk(tau)


def _bump(u, onset, duration, amplitude):
    """Zero-net lateral excursion 64 t^3 (1-t)^3 (zero velocity and acceleration at both ends)."""
    tau = np.clip((u - onset) / duration, 0.0, 1.0)
    return amplitude * 64.0 * tau**3 * (1.0 - tau) ** 3


def _beta_warp(rng, median_lo, median_hi):
    """Beta(a, b) parameters, both >= 1 (bounded jerk), whose median shifts the speed peak."""
    median = rng.uniform(median_lo, median_hi)
    concentration = rng.uniform(2.4, 4.0)
    a = max(1.0, median * (concentration - 2.0 / 3.0) + 1.0 / 3.0)
    b = max(1.0, concentration - a)
    return float(a), float(b)


def _schedule(rng, kind):
    """Sub-movements of one pattern in relative time: list of (onset, duration, amplitude, warp).

    Amplitudes sum to 1 (the last one absorbs rounding); times are rescaled to the window later.
    """
    subs = []
    if kind == "smooth":
        subs.append([0.0, 1.0, 1.0, _beta_warp(rng, 0.38, 0.55)])
        return subs
    if kind == "corrective":
        overshoot = rng.random() < 0.3
        a1 = rng.uniform(1.02, 1.07) if overshoot else rng.uniform(0.85, 0.97)
        d1 = 1.0
        subs.append([0.0, d1, a1, _beta_warp(rng, 0.35, 0.52)])
        n_corr = 1 if rng.random() < 0.6 else 2
        t = d1 * rng.uniform(0.65, 0.9)  # corrections overlap the primary's deceleration
        remaining = 1.0 - a1
        for i in range(n_corr):
            dur = rng.uniform(0.22, 0.35)
            amp = remaining * (rng.uniform(0.7, 0.9) if i < n_corr - 1 else 1.0)
            subs.append([t, dur, amp, (1.0, 1.0)])
            remaining -= amp
            t += dur * rng.uniform(0.6, 0.9)
        return subs
    if kind == "hesitant":
        a1 = rng.uniform(0.7, 0.88)
        d1 = 1.0
        subs.append([0.0, d1, a1, _beta_warp(rng, 0.38, 0.5)])
        pause = rng.uniform(0.04, 0.1)  # near-standstill before the final approach
        subs.append([d1 + pause, rng.uniform(0.55, 0.75), 1.0 - a1, (1.0, 1.0)])
        return subs
    if kind == "approach_slowdown":
        a1 = rng.uniform(0.75, 0.9)
        d1 = 1.0
        subs.append([0.0, d1, a1, _beta_warp(rng, 0.34, 0.45)])
        subs.append([d1 * rng.uniform(0.6, 0.85), rng.uniform(0.5, 0.7), 1.0 - a1, (1.0, 1.0)])
        return subs
    raise ValueError(f"unknown pattern kind {kind!r}; expected one of {KINDS}")


def _pattern_from_schedule(rng, subs, num_ticks):
    """Render a relative schedule into (num_ticks, 3) with per-axis timing/amplitude variation."""
    u = np.linspace(0.0, 1.0, num_ticks)
    span = max(s[0] + s[1] for s in subs)
    onset = rng.uniform(0.0, 0.08)  # reaction delay
    end = rng.uniform(0.86, 1.0)  # the wrist may arrive before the last tick and hold
    pattern = np.zeros((num_ticks, 3))
    overshoot_axis = rng.integers(3) if rng.random() < 0.3 else -1
    for axis in range(3):
        a_on = float(np.clip(onset + rng.normal(0.0, 0.015), 0.0, 0.1))
        a_end = float(np.clip(end + rng.normal(0.0, 0.02), 0.82, 1.0))
        scale = (a_end - a_on) / span
        amps = np.array([s[2] for s in subs])
        if len(subs) > 1:  # per-axis split between primary and the rest
            amps[0] += rng.normal(0.0, 0.02)
            if axis == overshoot_axis:
                amps[0] = max(amps[0], 1.0 + rng.uniform(0.02, 0.06))
            rest = amps[1:].sum()
            if abs(rest) > 1e-6:  # keep the relative sizes of the later sub-movements
                amps[1:] *= (1.0 - amps[0]) / rest
        amps[-1] = 1.0 - amps[:-1].sum()
        axis_p = np.zeros(num_ticks)
        for (t0, dur, _, warp), amp in zip(subs, amps):
            axis_p += _submovement(u, a_on + t0 * scale, dur * scale, amp, warp)
        primary_dur = subs[0][1] * scale
        axis_p += _bump(u, a_on, primary_dur, rng.normal(0.0, 0.025))
        pattern[:, axis] = axis_p
    if np.max(np.abs(pattern[-1] - 1.0)) > 1e-9 or np.max(np.abs(pattern[0])) > 1e-12:
        raise RuntimeError("pattern construction broke the 0 -> 1 boundary conditions")
    pattern[0] = 0.0
    pattern[-1] = 1.0
    return pattern


def generate_single_pattern(rng: np.random.Generator, kind: str | None = None,
                            num_ticks: int = NUM_TICKS) -> np.ndarray:
    """One (num_ticks, 3) normalised pattern; ``kind`` is drawn from ``KINDS`` when None."""
    if num_ticks < 8:
        raise ValueError(f"num_ticks must be >= 8 to resolve a movement, got {num_ticks}")
    if kind is None:
        kind = KINDS[rng.choice(len(KINDS), p=KIND_PROBABILITIES)]
    return _pattern_from_schedule(rng, _schedule(rng, kind), num_ticks)


def sample_rotation_change(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) per-axis (roll, pitch, yaw) rotation changes in radians (see module docstring)."""
    mag = _ROTATION_MEDIAN_DEG * np.exp(rng.normal(0.0, _ROTATION_LOG_SIGMA, size=(n, 3)))
    mag = np.clip(mag, *_ROTATION_CLIP_DEG)
    sign = np.where(rng.random((n, 3)) < 0.5, -1.0, 1.0)
    return np.deg2rad(sign * mag)


def generate_patterns(n: int = 200, n_train: int = 150, seed: int = 0) -> PatternSet:
    """``n`` patterns and ``n`` rotation-change samples, split ``n_train`` / ``n - n_train``."""
    if n < 2 or not 1 <= n_train < n:
        raise ValueError(f"need n >= 2 and 1 <= n_train < n, got n={n}, n_train={n_train}")
    rng = np.random.default_rng(seed)
    patterns = np.stack([generate_single_pattern(rng) for _ in range(n)])
    rotation = sample_rotation_change(rng, n)
    order = rng.permutation(n)
    return PatternSet(
        train=patterns[order[:n_train]],
        test=patterns[order[n_train:]],
        rotation_change=rotation,
        seed=seed,
    )


# --------------------------------------------------------------------------------------------
# Statistics (used by the CLI and the tests).


def speed_profile(pattern: np.ndarray) -> np.ndarray:
    """Speed in normalised units per window, at the mid-points of the ticks: (ticks - 1,)."""
    steps = pattern.shape[0] - 1
    return np.linalg.norm(np.diff(pattern, axis=0), axis=1) * steps


def peak_speed_time(pattern: np.ndarray) -> float:
    """Time of peak speed as a fraction of the window (parabolic refinement around the max)."""
    v = speed_profile(pattern)
    k = int(np.argmax(v))
    offset = 0.0
    if 0 < k < len(v) - 1:
        denom = v[k - 1] - 2 * v[k] + v[k + 1]
        if denom < 0:
            offset = 0.5 * (v[k - 1] - v[k + 1]) / denom
    return float((k + 0.5 + offset) / (pattern.shape[0] - 1))


def normalised_jerk(pattern: np.ndarray) -> float:
    """Dimensionless jerk sqrt(0.5 * int |jerk|^2 dt) over the window (min-jerk over it: ~19).

    Uses third finite differences of the normalised pattern per axis, max over axes; a smoothness
    score used in human-movement studies (Hogan & Sternad 2009).
    """
    steps = pattern.shape[0] - 1
    jerk = np.diff(pattern, n=3, axis=0) * steps**3
    return float(np.sqrt(0.5 * np.max(np.sum(jerk**2, axis=0)) / steps))


def pattern_statistics(patterns: np.ndarray) -> dict[str, float]:
    """Summary numbers: peak-speed time, time to 90 % of the distance, overshoot, jerk."""
    patterns = np.asarray(patterns, float)
    _validate_patterns("patterns", patterns)
    steps = patterns.shape[1] - 1
    peaks = np.array([peak_speed_time(p) for p in patterns])
    progress = patterns.mean(axis=2)
    t90 = np.array([np.argmax(p >= 0.9) for p in progress]) * POLICY_DT
    overshoot = np.clip(patterns.max(axis=(1, 2)) - 1.0, 0.0, None)
    jerk = np.array([normalised_jerk(p) for p in patterns])
    return {
        "n": float(len(patterns)),
        "peak_speed_time_mean": float(peaks.mean()),
        "peak_speed_time_std": float(peaks.std()),
        "peak_speed_time_min": float(peaks.min()),
        "peak_speed_time_max": float(peaks.max()),
        "time_to_90pct_mean_s": float(t90.mean()),
        "window_s": steps * POLICY_DT,
        "overshoot_mean": float(overshoot.mean()),
        "overshoot_max": float(overshoot.max()),
        "fraction_overshoot_gt_1pct": float(np.mean(overshoot > 0.01)),
        "normalised_jerk_median": float(np.median(jerk)),
        "normalised_jerk_max": float(jerk.max()),
    }
