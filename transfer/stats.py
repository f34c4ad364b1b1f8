"""Per-cell statistics: the Wilson interval of a success rate, the exact McNemar test of a paired drop."""

from __future__ import annotations

import math
from statistics import NormalDist


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion successes/n; (0, 1) when n == 0.

    Unlike the normal (Wald) interval it stays inside [0, 1] and keeps its coverage near 0 and 1,
    where a good policy's success rates live.
    """
    if isinstance(successes, bool) or isinstance(n, bool) or int(successes) != successes or int(n) != n:
        raise ValueError(f"wilson_interval: successes and n must be integers, got {successes!r}, {n!r}")
    successes, n = int(successes), int(n)
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"wilson_interval: expected 0 <= successes <= n, got successes={successes}, n={n}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"wilson_interval: confidence must be in (0, 1), got {confidence}")
    if n == 0:
        return 0.0, 1.0
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    p = successes / n
    z2n = z * z / n
    centre = (p + z2n / 2.0) / (1.0 + z2n)
    half = z / (1.0 + z2n) * math.sqrt(p * (1.0 - p) / n + z2n / (4.0 * n))
    # Exact bounds at the ends (the formula gives them up to rounding).
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


def mcnemar_exact(lost: int, gained: int) -> float:
    """Two-sided exact McNemar p-value of paired binary outcomes (1.0 when no pair is discordant).

    `lost`: episodes the reference succeeded and the cell failed; `gained`: the reverse. Under "no
    change" each discordant pair falls either way with probability 1/2, so the p-value is the
    two-sided binomial tail of min(lost, gained) out of lost + gained at 1/2.
    """
    for name, v in (("lost", lost), ("gained", gained)):
        if isinstance(v, bool) or int(v) != v or v < 0:
            raise ValueError(f"mcnemar_exact: {name} must be an integer >= 0, got {v!r}")
    n, k = int(lost) + int(gained), min(int(lost), int(gained))
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0 ** n
    return min(1.0, 2.0 * tail)
