"""Independent NumPy references for the scene tests: closest-point distances of the shapes."""

import numpy as np


def yaw_frame(p, c, yaw):
    d = p - c
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.stack([cy * d[..., 0] + sy * d[..., 1], -sy * d[..., 0] + cy * d[..., 1], d[..., 2]], -1)


def box(p, c, h, yaw=0.0):
    q = yaw_frame(p, c, yaw)
    closest = np.clip(q, -h, h)
    out = np.linalg.norm(q - closest, axis=-1)
    inside = np.all(np.abs(q) <= h, axis=-1)
    depth = np.min(h - np.abs(q), axis=-1)
    return np.where(inside, -depth, out)


def disc2d(radial, axial, r, z0, z1):
    """Solid of revolution in (radial >= 0, axial) coordinates: radial <= r, z0 <= axial <= z1."""
    cr = np.clip(radial, 0.0, r)
    cz = np.clip(axial, z0, z1)
    out = np.hypot(radial - cr, axial - cz)
    inside = (radial <= r) & (axial >= z0) & (axial <= z1)
    depth = np.minimum(r - radial, np.minimum(axial - z0, z1 - axial))
    return np.where(inside, -depth, out)


def cylinder_vertical(p, base, r, h):
    radial = np.hypot(p[..., 0] - base[0], p[..., 1] - base[1])
    return disc2d(radial, p[..., 2], r, base[2], base[2] + h)


def cylinder(p, a, b, r):
    u = (b - a) / np.linalg.norm(b - a)
    d = p - a
    along = d @ u
    radial = np.linalg.norm(d - along[..., None] * u, axis=-1)
    return disc2d(radial, along, r, 0.0, np.linalg.norm(b - a))


def capsule(p, a, b, r):
    """Distance to the segment's closest point (projection clamped to the segment) minus r."""
    ab = b - a
    s = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - a - s[..., None] * ab, axis=-1) - r


def capsule_sampled(p, a, b, r, samples=20001):
    """Brute-force capsule distance: minimum over dense points of the segment, minus r."""
    s = np.linspace(0.0, 1.0, samples)
    seg = a + s[:, None] * (b - a)
    return np.linalg.norm(p[..., None, :] - seg, axis=-1).min(-1) - r


def sphere(p, c, r):
    return np.linalg.norm(p - c, axis=-1) - r


def spokes(root, n, length, yaw, elevation):
    th = yaw + 2 * np.pi * np.arange(n) / max(n, 1)
    return root + length * np.stack([np.cos(th) * np.cos(elevation), np.sin(th) * np.cos(elevation),
                                     np.full(n, np.sin(elevation))], -1)


def ray_sphere(o, u, c, r):
    """Distance along unit rays u (..., 3) from o to the sphere, inf if missed."""
    oc = o - c
    b = (u * oc).sum(-1)
    disc = b * b - (oc @ oc - r * r)
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    return np.where((disc > 0) & (t > 0), t, np.inf)


def ray_box(o, u, lo, hi):
    with np.errstate(divide="ignore", invalid="ignore"):
        a = (lo - o) / u
        b = (hi - o) / u
    t_in = np.nanmax(np.minimum(a, b), axis=-1)
    t_out = np.nanmin(np.maximum(a, b), axis=-1)
    return np.where((t_in <= t_out) & (t_in > 0), t_in, np.inf)


def ray_vertical_cylinder(o, u, base, r, h):
    """Side-wall hits only (tall cylinders whose caps are out of view)."""
    ox, oy = o[0] - base[0], o[1] - base[1]
    a = u[..., 0] ** 2 + u[..., 1] ** 2
    b = 2 * (ox * u[..., 0] + oy * u[..., 1])
    c = ox * ox + oy * oy - r * r
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2 * a)
    z = o[2] + t * u[..., 2]
    ok = (disc > 0) & (t > 0) & (z >= base[2]) & (z <= base[2] + h)
    return np.where(ok, t, np.inf)


def quat_matrix(q):
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def quat_yaw_pitch(yaw, pitch):
    """Quaternion of yaw about world z then nose-up pitch (rad)."""
    qz = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    qy = np.array([np.cos(-pitch / 2), 0, np.sin(-pitch / 2), 0])
    w1, x1, y1, z1 = qz
    w2, x2, y2, z2 = qy
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
