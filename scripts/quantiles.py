"""The scripts' one quantile: linear interpolation between order statistics (numpy's default),
so that pooled tables agree with the Rust side's `stats::quantile`."""


def quantile(xs, q):
    xs = sorted(xs)
    pos = q * (len(xs) - 1)
    lo = int(pos)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)
