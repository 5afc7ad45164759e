"""Synthetic colour worlds with known word meanings, for the semantics tests."""

from __future__ import annotations

import numpy as np

PROTOS = {
    "red": (45.0, 60.0, 40.0),
    "green": (50.0, -45.0, 30.0),
    "blue": (35.0, 10.0, -45.0),
    "yellow": (80.0, -5.0, 75.0),
    "white": (90.0, 0.0, 0.0),
}


def make_object(rng, words, noise: float = 3.0, impertinent: int = 1):
    """Features of an object named by ``words``: 2 patches per word near its prototype
    (large areas) plus ``impertinent`` small patches of a random unnamed colour."""
    feats, weights = [], []
    for w in words:
        for _ in range(2):
            feats.append(np.array(PROTOS[w]) + rng.normal(0, noise, 3))
            weights.append(rng.uniform(0.2, 0.5))
    for _ in range(impertinent):
        feats.append(rng.uniform([20, -20, -20], [60, 20, 20]))  # dull shadow-like colour
        weights.append(rng.uniform(0.005, 0.02))
    return np.array(feats), np.array(weights)


def make_world(seed: int = 0, n: int = 24, vocab=tuple(PROTOS)):
    """n objects with one or two words each; returns [(features, weights, words)]."""
    rng = np.random.default_rng(seed)
    out = []
    vocab = list(vocab)
    for i in range(n):
        k = 1 if i % 3 == 0 else 2
        words = sorted(rng.choice(vocab, size=k, replace=False).tolist())
        x, w = make_object(rng, words)
        out.append((x, w, tuple(words)))
    return out
