"""The numpy probe-ray cast through tets that the core's probe_tets replaced, kept as its
oracle (tests/test_probe.py)."""

import numpy as np

FACES = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))  # the face opposite each vertex


def cast_tets(xyz, node_values, spans, count, grid, out, weight=1.0):
    """Probe rays through tets with camera-space vertex coordinates xyz = (x, y, z), each
    (4, m); node_values (4, m), or (1, m) for a cell value."""
    # Barycentric coordinate i as a linear function nx x + ny y + nz z - c (1 at vertex i,
    # 0 on the opposite face): planes[4 i: 4 i + 4] = (nx, ny, nz, c), one column per tet.
    x, y, z = xyz
    planes = np.empty((16, x.shape[1]))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for i, (a, b, c) in enumerate(FACES):
            ux, uy, uz = x[b] - x[a], y[b] - y[a], z[b] - z[a]
            wx, wy, wz = x[c] - x[a], y[c] - y[a], z[c] - z[a]
            nx, ny, nz = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
            scale = 1.0 / (nx * (x[i] - x[a]) + ny * (y[i] - y[a]) + nz * (z[i] - z[a]))
            nx, ny, nz = nx * scale, ny * scale, nz * scale
            planes[4 * i:4 * i + 4] = nx, ny, nz, nx * x[a] + ny * y[a] + nz * z[a]
    count = np.where(np.isfinite(planes).all(axis=0), count, 0)  # degenerate tets: none
    per_node = len(node_values) == 4
    for item, ray in grid.pairs(spans, count):
        g = planes[:, item]
        dx, dy = grid.dx[ray], grid.dy[ray]
        z_lo = np.full(len(item), -np.inf)
        z_hi = np.full(len(item), np.inf)
        alpha = np.zeros(len(item))
        beta = np.zeros(len(item)) if per_node else node_values[0, item]
        # Along the ray (x0 + z dx, y0 + z dy, z): lambda_i = A_i z + B_i >= 0 inside.
        with np.errstate(divide="ignore", invalid="ignore"):
            for i in range(4):
                A = g[4 * i] * dx
                A += g[4 * i + 1] * dy
                A += g[4 * i + 2]
                B = -g[4 * i + 3]
                if not grid.perspective:
                    B = B + g[4 * i] * grid.x0[ray] + g[4 * i + 1] * grid.y0[ray]
                root = -B / A
                np.maximum(z_lo, root, out=z_lo, where=A > 0)
                np.minimum(z_hi, root, out=z_hi, where=A < 0)
                z_hi[(A == 0) & (B < 0)] = -np.inf
                if per_node:
                    vi = node_values[i, item]
                    alpha += A * vi
                    beta += B * vi
        grid.deposit(out, ray, z_lo, z_hi, alpha, beta, grid.kappa_of, weight)


