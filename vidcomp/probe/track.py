"""Temporal stability of detected lights: identities, steady intensities, no popping, no lag.

* Identities: detections are matched to each track's constant-velocity
  prediction by angle (Hungarian assignment gated at ``gate_deg``, then a
  second pass at ``4 x gate_deg`` for what is left, so a fast light keeps its
  identity instead of leaving a held ghost behind); unmatched detections
  start new tracks.
* Directions are each frame's own.  A frame's direction error is a few
  hundredths of a degree (bench/probes.md), far below what a filter could
  remove, while any filter lags a moving light (a One Euro filter lagged a
  light moving 5 degrees a frame by 1.2 degrees on average): so there is none.
* Intensities: a One Euro filter (Casiez et al., CHI 2012) per track, a low
  cut-off while the light stands still (flicker is averaged away), rising with
  its angular speed.
* No popping: an established point light (seen in ``established`` frames) that finds
  no detection is held for up to ``hold_frames`` frames at its constant-velocity
  prediction (a light hidden for a frame does not vanish from the composite,
  nor stop where it was), then dropped; a new light is reported from its first
  frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = ["LightTracker"]


def _alpha(cutoff, dt):
    tau = 1.0 / (2 * math.pi * cutoff)
    return 1.0 / (1.0 + tau / dt)


@dataclass
class _Track:
    ident: int
    det: object
    direction: np.ndarray
    intensity: np.ndarray
    speed: float = 0.0
    missed: int = 0
    raw: np.ndarray = None
    velocity: np.ndarray = None
    seen: int = 1

    def predicted(self, frames: int = 1):
        raw = self.direction if self.raw is None else self.raw
        p = raw + (0.0 if self.velocity is None else frames * self.velocity)
        return p / np.linalg.norm(p)


@dataclass
class LightTracker:
    """Tracks lights over frames.  ``fps``: frame rate; cut-offs in Hz, ``beta`` in s/rad."""
    fps: float = 30.0
    gate_deg: float = 6.0
    hold_frames: int = 1
    established: int = 3
    min_cutoff: float = 1.5
    beta: float = 4.0
    d_cutoff: float = 1.0
    tracks: list = field(default_factory=list)
    _next: int = 0

    def update(self, detections) -> list:
        """The frame's lights: smoothed, with stable ``ident``; held tracks included."""
        dt = 1.0 / self.fps
        matched = {}
        if self.tracks and detections:
            td = np.array([t.predicted() for t in self.tracks])
            dd = np.array([d.direction for d in detections])
            ang = np.degrees(np.arccos(np.clip(td @ dd.T, -1, 1)))
            for gate in (self.gate_deg, 4 * self.gate_deg):
                free_r = [r for r in range(len(self.tracks)) if r not in matched.values()]
                free_c = [c for c in range(len(detections)) if c not in matched]
                if not free_r or not free_c:
                    break
                sub = ang[np.ix_(free_r, free_c)]
                cost = np.where(sub <= gate, sub, 1e6)
                rows, cols = linear_sum_assignment(cost)
                for r, c in zip(rows, cols):
                    if cost[r, c] < 1e6:
                        matched[free_c[c]] = free_r[r]
        out = []
        updated = set()
        for c, det in enumerate(detections):
            if c in matched:
                t = self.tracks[matched[c]]
                raw_speed = math.acos(min(1.0, float(t.direction @ det.direction))) / dt
                t.speed += _alpha(self.d_cutoff, dt) * (raw_speed - t.speed)
                a = _alpha(self.min_cutoff + self.beta * t.speed, dt)
                t.direction = det.direction.copy()
                t.intensity = t.intensity + a * (det.intensity - t.intensity)
                t.seen += 1
                if t.raw is not None:
                    v = det.direction - t.raw
                    t.velocity = v if t.velocity is None else t.velocity + 0.5 * (v - t.velocity)
                t.raw = det.direction.copy()
                t.det, t.missed = det, 0
            else:
                t = _Track(self._next, det, det.direction.copy(), det.intensity.astype(float).copy(),
                           raw=det.direction.copy())
                self._next += 1
                self.tracks.append(t)
            updated.add(t.ident)
        keep = []
        for t in self.tracks:
            if t.ident not in updated:
                t.missed += 1
                t.direction = t.predicted(t.missed)
            if t.missed == 0 or (t.missed <= self.hold_frames and t.seen >= self.established and not t.det.extended):
                keep.append(t)
        self.tracks = keep
        for t in self.tracks:
            det = t.det
            out.append(type(det)(det.pixel, t.direction.copy(), t.intensity.copy(), det.saturated, det.extended,
                                 det.area_px, t.ident))
        return out
