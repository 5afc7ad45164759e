"""numba kernels of Algorithm 5 and of the proximity growth used by mutation.

Random numbers come from numba's own generator, seeded on each call from the caller's
numpy Generator, so results are reproducible given the learner's seed.
"""

# ruff: noqa: NPY002 - numba kernels use numba's own generator, seeded per call
from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _weighted_pick(cand, n_cand, p):
    tot = 0.0
    for i in range(n_cand):
        tot += p[i]
    u = np.random.random() * tot
    acc = 0.0
    for i in range(n_cand):
        acc += p[i]
        if u <= acc:
            return cand[i]
    return cand[n_cand - 1]


@numba.njit(cache=True, nogil=True)
def _add(a, f, r, D, mind, sumd, cnt, far):
    a[f] = r
    cnt[r] += 1
    n = D.shape[0]
    for g in range(n):
        d = D[g, f]
        if d < mind[r, g]:
            mind[r, g] = d
        sumd[r, g] += d
        if d < far[g]:
            far[g] = d


@numba.njit(cache=True, nogil=True)
def generate(D, allowed, eligible, w, spec, spec_power, scale, shared_pool, seed_weighted, seed):
    """Algorithm 5 (coherent belief generation); returns the assignment (-1 = none)."""
    np.random.seed(seed)
    n, k = allowed.shape
    a = np.full(n, -1, np.int64)
    remf = eligible.copy()
    pools = np.zeros((n, k), np.bool_)
    for f in range(n):
        for r in range(k):
            pools[f, r] = allowed[f, r] and eligible[f]
    mind = np.full((k, n), np.inf)
    sumd = np.zeros((k, n))
    cnt = np.zeros(k, np.int64)
    far = np.full(n, np.inf)
    cand = np.empty(n, np.int64)
    p = np.empty(n)
    while True:
        progressed = False
        order = np.random.permutation(k)
        for oi in range(k):
            r = order[oi]
            m = 0
            for f in range(n):
                if shared_pool:
                    ok = remf[f] and allowed[f, r]
                else:
                    ok = pools[f, r] and a[f] < 0
                if ok:
                    cand[m] = f
                    m += 1
            if m == 0:
                continue
            progressed = True
            keep = True
            if cnt[r] == 0:
                if seed_weighted:
                    for i in range(m):
                        p[i] = w[cand[i]] * (spec[cand[i], r] ** spec_power + 1e-9)
                    f = _weighted_pick(cand, m, p)
                else:
                    best = -1.0
                    f = -1
                    for i in range(m):
                        v = far[cand[i]]
                        if v > best:
                            best = v
                            f = cand[i]
                    if not np.isfinite(best):
                        f = cand[np.random.randint(0, m)]
            else:
                best = np.inf
                f = cand[0]
                for i in range(m):
                    v = mind[r, cand[i]]
                    if v < best:
                        best = v
                        f = cand[i]
                dst = min(1.0, sumd[r, f] / cnt[r] / scale)
                keep = np.random.random() > dst
            if keep:
                _add(a, f, r, D, mind, sumd, cnt, far)
            if shared_pool:
                remf[f] = False
            else:
                pools[f, r] = False
        if not progressed:
            break
    return a


@numba.njit(cache=True, nogil=True)
def grow(a, r, pool, seed_f, D, scale, seed):
    """Rebuild X(r) in ``a`` (in place) from the features in ``pool``: ``seed_f`` first,
    then nearest-first, each kept with probability 1 - mean distance / scale."""
    np.random.seed(seed)
    n = D.shape[0]
    mind = np.full(n, np.inf)
    sumd = np.zeros(n)
    cnt = 0
    pool = pool.copy()
    a[seed_f] = r
    pool[seed_f] = False
    for g in range(n):
        mind[g] = D[g, seed_f]
        sumd[g] = D[g, seed_f]
    cnt = 1
    while True:
        best = np.inf
        f = -1
        for g in range(n):
            if pool[g] and mind[g] < best:
                best = mind[g]
                f = g
        if f < 0:
            break
        pool[f] = False
        dst = min(1.0, sumd[f] / cnt / scale)
        if np.random.random() > dst:
            a[f] = r
            cnt += 1
            for g in range(n):
                d = D[g, f]
                if d < mind[g]:
                    mind[g] = d
                sumd[g] += d
    return a
