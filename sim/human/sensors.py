"""Sensor corruption of one device stream: white noise, spikes, dropped and duplicated samples.

A stream is a set of payload fields, each (n_samples, k) on the same samples (indexed by the
device sequence number seq = 0..n-1). Channels are numbered across fields in order (for
``/gaze``: gaze u, v, target u, v, obstacle u, v). Spikes are outliers of k * sd (k uniform in
``spike_sigma``, random sign) on single (sample, channel) pairs. Dropped samples are missing from
the output (their seq is skipped); a duplicated sample is emitted twice in a row, with the same
seq, time and payload. Samples marked ``absent`` (blinks) are not emitted and are neither
dropped nor duplicated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import SensorConfig


@dataclass(frozen=True)
class CorruptedStream:
    """Emitted samples (in emission order) and what was done to them.

    ``order`` holds, per emitted message, the seq of its sample (duplicates repeat it);
    ``fields`` the noisy payloads indexed by seq (all n samples); ``spikes`` (m, 2) [seq,
    channel] of emitted samples; ``dropped`` and ``duplicated`` seq lists.
    """

    order: np.ndarray
    fields: dict[str, np.ndarray]
    spikes: np.ndarray
    dropped: np.ndarray
    duplicated: np.ndarray


def corrupt(
    truth: dict[str, np.ndarray],
    noise_sd: dict[str, float],
    cfg: SensorConfig,
    rng: np.random.Generator,
    absent: np.ndarray | None = None,
) -> CorruptedStream:
    """Add noise and spikes to every field, choose dropped and duplicated samples.

    ``truth`` maps field name -> (n, k) noise-free values; ``noise_sd`` the white-noise sd of
    each field (same units). ``absent`` (n,) bool marks samples that are never emitted.
    """
    names = list(truth)
    n = next(iter(truth.values())).shape[0]
    widths = [truth[k].shape[1] for k in names]
    sd = np.concatenate([np.full(w, noise_sd[k]) for k, w in zip(names, widths, strict=True)])
    clean = np.concatenate([truth[k] for k in names], axis=1)
    n_ch = clean.shape[1]
    noisy = clean + sd[None, :] * rng.standard_normal((n, n_ch))
    spike_mask = rng.random((n, n_ch)) < cfg.spike_fraction
    k = rng.uniform(*cfg.spike_sigma, size=(n, n_ch)) * rng.choice([-1.0, 1.0], size=(n, n_ch))
    drop = rng.random(n) < cfg.drop_fraction
    dup = rng.random(n) < cfg.duplicate_fraction
    absent = np.zeros(n, bool) if absent is None else np.asarray(absent, bool)
    drop[[0, -1]] = False  # the first and last samples always arrive
    drop &= ~absent
    emitted = ~(drop | absent)
    dup &= emitted
    spike_mask &= emitted[:, None]
    noisy = noisy + np.where(spike_mask, k * sd[None, :], 0.0)
    fields = {}
    col = 0
    for name, w in zip(names, widths, strict=True):
        fields[name] = noisy[:, col : col + w]
        col += w
    seqs = np.flatnonzero(emitted)
    order = np.repeat(seqs, np.where(dup[seqs], 2, 1))
    spikes = np.argwhere(spike_mask)
    return CorruptedStream(
        order=order,
        fields=fields,
        spikes=spikes,
        dropped=np.flatnonzero(drop),
        duplicated=np.flatnonzero(dup),
    )
