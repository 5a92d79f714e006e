#!/usr/bin/env python3
"""How far the silhouette of a surface of surfels lies outside the surface itself.

A cylinder (radius R, 60 cm long, axis vertical) is tiled with round surfels tangent to it, their
centres on it, opacity 0.999, spaced two standard deviations apart (rows offset by half a
spacing), and rendered side-on from 2.5 m at 256² (a 48.5° field of view: 8.8 mm pixels, as
the synthetic subjects' rigs). The width of its α > 0.5 coverage across 20 rows, averaged over
16 sub-pixel shifts of the camera, is compared with the true projected width; half the
difference is the overshoot of each side, in pixels. Also reported: α at the cylinder's axis.

    scripts/rim_overshoot.py [--variance V ...]   (default: 0.125 0.25 0.375, and no factor)
Needs `import dama` (scripts/setup.sh makes it importable for /usr/bin/python3).
"""
import argparse
import math

import torch

import dama


def quat_from_columns(u, v, n):
    """Unit quaternion (w,x,y,z) of the rotation whose columns are u, v, n."""
    m = [[u[0], v[0], n[0]], [u[1], v[1], n[1]], [u[2], v[2], n[2]]]
    w = math.sqrt(max(0.0, 1 + m[0][0] + m[1][1] + m[2][2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + m[0][0] - m[1][1] - m[2][2])) / 2, m[2][1] - m[1][2])
    y = math.copysign(math.sqrt(max(0.0, 1 - m[0][0] + m[1][1] - m[2][2])) / 2, m[0][2] - m[2][0])
    z = math.copysign(math.sqrt(max(0.0, 1 - m[0][0] - m[1][1] + m[2][2])) / 2, m[1][0] - m[0][1])
    return [w, x, y, z]


def cylinder(radius, sigma, length=0.6):
    spacing = 2 * sigma
    around, along = int(2 * math.pi * radius / spacing), int(length / spacing)
    means, quats = [], []
    for i in range(around):
        t = 2 * math.pi * i / around
        q = quat_from_columns((math.cos(t), 0, -math.sin(t)), (0, 1, 0), (math.sin(t), 0, math.cos(t)))
        for j in range(along):
            y = -length / 2 + (j + 0.5 * (i % 2)) * spacing
            means.append([radius * math.sin(t), y, radius * math.cos(t)])
            quats.append(q)
    n = len(means)
    return (torch.tensor(means), torch.tensor(quats), torch.full((n, 2), sigma),
            torch.full((n,), 0.999), torch.ones(n, 1))


def overshoot(radius, sigma, variance, res=256, distance=2.5, shifts=16):
    means, quats, scales, opacities, features = cylinder(radius, sigma)
    width_px = coverage = axis_alpha = 0.0
    for k in range(shifts):
        fx = dama.look_at((0, 0, distance), (0, 0, 0), width=res, height=res).K[0, 0].item()
        dx = k / shifts * distance / fx
        cam = dama.look_at((dx, 0, distance), (dx, 0, 0), width=res, height=res)
        r = dama.rasterize(means, quats, scales, opacities, features, cam,
                           antialiased=variance is not None,
                           antialias_variance=variance if variance is not None else 0.125)
        rows = r["alpha"][res // 2 - 10:res // 2 + 10, :, 0]
        coverage += (rows > 0.5).double().sum(1).mean().item()
        axis_alpha += rows[:, res // 2].mean().item()
    true_width = 2 * radius / math.sqrt(1 - (radius / distance) ** 2) * fx / distance
    return (coverage / shifts - true_width) / 2, axis_alpha / shifts


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--variance", type=float, nargs="*", default=[0.125, 0.25, 0.375])
    a = p.parse_args()
    print("| factor σ² (px²) | R (mm) | surfel σ (mm) | overshoot per side (px) | α on the axis |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for variance in [None] + a.variance:
        for sigma in (0.006, 0.003):
            for radius in (0.05, 0.15):
                px, alpha = overshoot(radius, sigma, variance)
                name = "no factor" if variance is None else f"{variance:g}"
                print(f"| {name} | {radius * 1000:.0f} | {sigma * 1000:.0f} | {px:+.3f} | {alpha:.3f} |")


if __name__ == "__main__":
    main()
