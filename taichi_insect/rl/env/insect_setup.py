"""What an env builds once from its config: the simulator of its species, the scene's sensors
(the contact checker, the depth camera) and the per-insect time limits."""

from __future__ import annotations

import numpy as np
import torch

from taichi_insect.physics.simulator import Simulator
from taichi_insect.physics.species import body_semi_axes_m, species_for_physics


def build_simulator(config) -> tuple[Simulator, np.ndarray]:
    """(the Simulator, species_index (N,)): sub-environment i flies config.species[i % S], at the
    control interval and latches of its species (the simulation section's control_wingbeats and
    latches_per_wingbeat)."""
    keys = list(config.species)
    names = [species_for_physics(s, config.physics) for s in keys]
    species_index = np.arange(config.num_envs) % len(names)
    sim_cfg = config.simulation
    beats = [sim_cfg.control_wingbeats.get(s, 2.0) for s in keys]
    latches = [sim_cfg.latches_per_wingbeat.get(s, 1) for s in keys]
    sim = Simulator(names, species_index, model=sim_cfg.model, kinematics=sim_cfg.kinematics,
                    control_wingbeats=beats, latches_per_wingbeat=latches, dynamics=config.dynamics,
                    terms=config.flow_terms)
    return sim, species_index


def build_sensors(scene, species, species_index, config):
    """(SceneCollider of the insects' body ellipsoids, DepthCamera mounted at the head or None
    without vision; the camera sees the other insects as the same ellipsoids when it is given
    the env's insect grid)."""
    from taichi_insect.scenes.camera import DepthCamera, SceneArrays
    from taichi_insect.scenes.collision import SceneCollider

    n = len(species_index)
    arrays = SceneArrays(scene)
    semi = body_semi_axes_m(species, species_index)
    collider = SceneCollider(scene, semi, n, scene_arrays=arrays)
    if not config.vision_on:
        return collider, None
    mounts = np.array([[s.body_length_m / 2, 0.0, 0.0] for s in species])[species_index]
    cam = config.sensors
    camera = DepthCamera(scene, n, resolution=cam.image_size, fov_deg=cam.fov_deg,
                         range_m=cam.depth_range_m, nearest=cam.nearest_obstacles,
                         mount_m=mounts, scene_arrays=arrays, body_semi_axes_m=semi)
    return collider, camera


def episode_steps(task, config, species, species_index, scene, period: torch.Tensor) -> torch.Tensor:
    """(N,) int64 control steps per episode (at least 1): the species' time limit
    (the termination section's episode_seconds, others 2 s) as the task extends it, over the
    control period (N,) s."""
    limit = np.array([config.termination.episode_seconds.get(s, 2.0) for s in config.species])[species_index]
    v_max = np.array([s.statistics["speed_range_m_s"][1] for s in species])[species_index]
    limit = task.episode_limit_s(limit, scene, v_max)
    steps = np.maximum(1, np.round(limit / period.cpu().numpy())).astype(np.int64)
    return torch.as_tensor(steps, device=period.device)
