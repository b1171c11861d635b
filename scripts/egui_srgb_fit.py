#!/usr/bin/env python3
"""Derives and checks the polynomial sRGB conversions of shaders/egui.wgsl (pure Python).

The explorer replaces bevy_egui's `pow`-based conversions, which dominate egui's cost on a
software rasteriser, by two fits on the non-linear segments:
  linear(s) = ((s + 0.055) / 1.055)^2.4 on [0.04045, 1], a degree-5 polynomial in s;
  gamma(l)  = 1.055 l^(1/2.4) - 0.055  on [0.0031308, 1], a degree-4 polynomial in w = l^(1/8).
It prints the coefficients and the byte errors of egui's two paths against the exact formulas,
with the shader's arithmetic rounded to f32 and the sRGB render target's store rounded to 8 bits:
a colour fill (texel 1, so only linear(vertex colour)) and every texel x vertex-colour pair.

    python3 scripts/egui_srgb_fit.py
"""
import struct


def f32(x):
    return struct.unpack("f", struct.pack("f", x))[0]


def solve(a, b):
    """Gaussian elimination with partial pivoting (the systems are 6 x 6 at most)."""
    n = len(b)
    m = [row[:] + [b[i]] for i, row in enumerate(a)]
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(m[r][c]))
        m[c], m[p] = m[p], m[c]
        for r in range(c + 1, n):
            f = m[r][c] / m[c][c]
            for k in range(c, n + 1):
                m[r][k] -= f * m[c][k]
    x = [0.0] * n
    for r in reversed(range(n)):
        x[r] = (m[r][n] - sum(m[r][k] * x[k] for k in range(r + 1, n))) / m[r][r]
    return x


def fit(f, lo, hi, deg, n=2000, rounds=100):
    """Near-minimax polynomial by Lawson's iteratively reweighted least squares."""
    xs = [lo + (hi - lo) * i / (n - 1) for i in range(n)]
    ys = [f(x) for x in xs]
    w = [1.0] * n
    for _ in range(rounds):
        a = [[sum(w[i] * xs[i] ** (j + k) for i in range(n)) for k in range(deg + 1)] for j in range(deg + 1)]
        b = [sum(w[i] * ys[i] * xs[i] ** j for i in range(n)) for j in range(deg + 1)]
        c = solve(a, b)
        e = [abs(horner(c, x) - y) for x, y in zip(xs, ys)]
        s = sum(wi * ei for wi, ei in zip(w, e))
        w = [wi * ei / s * n + 1e-300 for wi, ei in zip(w, e)]
    return c, max(e)


def horner(c, x, r=lambda v: v):
    acc = r(c[-1])
    for k in reversed(range(len(c) - 1)):
        acc = r(r(acc * x) + r(c[k]))
    return acc


def lin(s):
    return s / 12.92 if s <= 0.04045 else ((s + 0.055) / 1.055) ** 2.4


def gam(v):
    return v * 12.92 if v <= 0.0031308 else 1.055 * v ** (1 / 2.4) - 0.055


def store(v):
    return round(gam(min(max(v, 0.0), 1.0)) * 255)


def main():
    cl, el = fit(lambda s: ((s + 0.055) / 1.055) ** 2.4, 0.04045, 1.0, 5)
    cg, eg = fit(lambda w: 1.055 * w ** (10 / 3) - 0.055, 0.0031308**0.125, 1.0, 4)
    print("linear_from_gamma, degree 5 in s:", ", ".join(f"{c:.9e}" for c in cl), f"(max error {el:.2e})")
    print("gamma_from_linear, degree 4 in w:", ", ".join(f"{c:.9e}" for c in cg), f"(max error {eg:.2e})")

    def lin_fast(s):
        return f32(s / 12.92) if s < 0.04045 else horner(cl, s, f32)

    def gam_fast(v):
        return f32(v * 12.92) if v < 0.0031308 else horner(cg, f32(f32(f32(v**0.5) ** 0.5) ** 0.5), f32)

    fills = [store(lin_fast(f32(b / 255))) - b for b in range(256)]
    print("colour fill: bytes that differ", sum(1 for d in fills if d), "of 256, largest", max(map(abs, fills)))
    texels = [f32(lin(b / 255)) for b in range(256)]
    diffs = [
        store(lin_fast(f32(gam_fast(t) * (v / 255)))) - store(lin(gam(t) * (v / 255)))
        for t in texels
        for v in range(256)
    ]
    print("texel x colour: pairs that differ", sum(1 for d in diffs if d), "of", len(diffs), "largest", max(map(abs, diffs)))


if __name__ == "__main__":
    main()
