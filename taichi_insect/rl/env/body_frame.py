"""Body-frame math of the observations: Euler angles and rotations of body->world unit
quaternions (w, x, y, z), batched over insects (float64 torch tensors)."""

from __future__ import annotations

import torch


def euler_angles(q: torch.Tensor) -> torch.Tensor:
    """(N, 3) roll, pitch (nose up), yaw from (N, 4) quaternions (w, x, y, z)."""
    w, x, y, z = q.unbind(-1)
    pitch = torch.asin(torch.clamp(2 * (x * z - w * y), -1.0, 1.0))
    roll = torch.atan2(2 * (y * z + w * x), 1 - 2 * (x * x + y * y))
    yaw = torch.atan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))
    return torch.stack([roll, pitch, yaw], -1)


def rotation_matrices(q: torch.Tensor) -> torch.Tensor:
    """(N, 3, 3) body->world rotation matrices R(q) of (N, 4) quaternions (w, x, y, z)."""
    w, x, y, z = q.unbind(-1)
    return torch.stack([
        torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        torch.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        torch.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def rotate_into_body(q: torch.Tensor, v: torch.Tensor, r: torch.Tensor | None = None) -> torch.Tensor:
    """R(q)^T v for (N, 4) quaternions and (N, 3) world vectors; r: R(q) when already built
    (rotation_matrices(q)), to rotate several vectors by one build."""
    return torch.einsum("nji,nj->ni", rotation_matrices(q) if r is None else r, v)
