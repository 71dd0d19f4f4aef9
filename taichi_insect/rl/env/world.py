"""World terms: the air the insects fly in.

The env's wind field (taichi_insect/wind/, docs/wind.md) is the simulation section's `wind` table
(`EnvConfig.simulation.wind`), else the scene's `[wind]` table, else still air. Each step, before the
physics, `blow` samples it at every insect's centre of mass at the insect's time since its reset
(Simulator.time) and hands the velocity, its gradient and its rate to the simulator
(Simulator.set_air), which carries them over the wings and the control interval to first order
(kernels/coupled.py). The reset event `wind` redraws the field's random parameters (a turbulence's
modes and mean direction, a gust's start time) of the insects being reset, from their seeds and
episodes (the draw depends on nothing else), and carries insects spawned in level flight with the
air (their trim speed is an airspeed). Still air costs nothing: the air is left at zero.
"""

from __future__ import annotations

import numpy as np
import torch

from taichi_insect.physics.kinematics import PHASE
from taichi_insect.rl.env.trim_commands import level_trim
from taichi_insect.wind import build_wind


def wind_config(config, scene) -> dict:
    """The wind table an env flies in: the simulation section's, else the scene's, else still air."""
    if config.simulation.wind is not None:
        return dict(config.simulation.wind)
    return dict(getattr(scene, "wind", None) or {"kind": "still"})


def build_field(config, scene, num_envs: int, wing_length_m=None):
    """The env's wind field (taichi_insect.wind.WindField) for its N insects; wing_length_m (N,) m:
    each insect's wing length, the radius of the air's linear fit of a turbulence with air_fit =
    "wing" (a part of a sum too)."""
    field = build_wind(wind_config(config, scene), num_envs)
    for part in getattr(field, "parts", [field]):
        if getattr(part, "air_fit", "centre") == "wing":
            part.set_fit_radius(wing_length_m)
    return field


def blow(env):
    """The air at every insect for the coming control interval (Simulator.set_air)."""
    field = env.wind
    if not field.nonzero:
        return
    sample = field.sample(env.sim.position.detach().double().cpu(), env.sim.time.detach().double().cpu())
    env.sim.set_air(sample.velocity, sample.gradient, sample.rate)


def redraw(env, d):
    """The reset event: new random parameters of the field for the insects being reset (keyed by
    each insect's seed and episode, or its world's first insect's where insects share worlds, so
    that a world's insects fly through one field), their air
    sampled at the spawn (time 0) and their rest wake restarted in it (the spawn, before this
    event, started it in the air of the last step)."""
    if not env.wind.nonzero:
        return
    keys = d.idx if env.worlds is None else env.worlds.leaders(d.idx)  # a world flies in one air
    env.wind.redraw(d.idx.cpu(), env.seeds[keys].cpu(), env.episode[keys].cpu())
    sample = env.wind.sample(env.sim.position.detach().double().cpu(), env.sim.time.detach().double().cpu())
    rows = torch.cat([sample.velocity, sample.gradient.reshape(-1, 9), sample.rate], 1)
    env.sim.air[d.idx] = rows.to(env.sim.air)[d.idx.to(env.sim.air.device)]
    carry_in_flight_spawns(env, d, sample.velocity)
    face_the_wind(env, d, sample.velocity)
    env.sim.settle_wake(d.idx)


def carry_in_flight_spawns(env, d, air_velocity):
    """Insects spawned in level flight (events.spawn_speed_m_s > 0) fly at their trim speed through
    the air, not over the ground: add the air's velocity at the spawn (air_velocity (N, 3) world
    m/s) to theirs. An insect spawned at rest stays at rest over the ground; a task's own spawn
    motion (`track`: the reference's ground velocity) is kept as it is."""
    flying = torch.as_tensor(env.spawn.speed[d.sel] > 0)
    if not flying.any() or env.task.spawn_motion(d.target, d.yaw) is not None:
        return
    rows = d.idx[flying.to(d.idx.device)]
    velocity = env.sim.velocity
    velocity[rows] = velocity[rows] + air_velocity.to(velocity)[rows.to(air_velocity.device)]


FACE_WIND_MIN_M_S = 0.05
"""Below this horizontal air speed (m/s) at the spawn, `face_the_wind` leaves the spawn as it is."""


def face_the_wind(env, d, air_velocity):
    """events.spawn_into_wind: insects spawned at rest over the ground (no spawn speed, no task
    spawn motion) start as a fly already holding its station in the wind: facing the horizontal
    air at the spawn (air_velocity (N, 3) world m/s), at the body pitch and wingbeat frequency of
    level flight at that airspeed (trim_commands.level_trim), still at rest over the ground, at
    the spawn's point and wingbeat phase. Where that air is slower than FACE_WIND_MIN_M_S they
    keep the spawn's heading and hover trim. An insect that faces the wind flies forward through
    it, the way flies hold their place in a wind (upwind orientation, anemotaxis: Budick &
    Dickinson 2006, J Exp Biol 209:3001), not sideways or backwards at the heading it was given."""
    if not env.config.events.spawn_into_wind:
        return
    at_rest = torch.as_tensor(env.spawn.speed[d.sel] == 0)
    if env.task.spawn_motion(d.target, d.yaw) is not None or not at_rest.any():
        return
    air = air_velocity.double().cpu()[d.idx.cpu()]
    rows = at_rest & (air[:, :2].norm(dim=-1) >= FACE_WIND_MIN_M_S)
    if not rows.any():
        return
    sim, cfg = env.sim, env.config
    idx, air = d.idx[rows.to(d.idx.device)], air[rows]
    trims = [level_trim(sim.species[int(sim.species_id[i])], cfg.simulation.model, cfg.simulation.kinematics,
                        cfg.physics, float(speed)) for i, speed in zip(idx.tolist(), air[:, :2].norm(dim=-1))]
    rows_sim = idx.to(sim.device)
    mask = torch.zeros(env.num_envs, dtype=torch.bool, device=sim.device)
    mask[rows_sim] = True
    sim.reset(mask=mask, position=sim.position.double()[rows_sim].cpu().numpy(),
              pitch=np.array([p for _, p in trims]), yaw=torch.atan2(-air[:, 1], -air[:, 0]).numpy(),
              phase=sim.wingbeat[rows_sim, 0, PHASE].cpu().numpy(), velocity=np.zeros((len(idx), 3)),
              frequency=np.repeat(np.array([f for f, _ in trims])[:, None], 2, 1))


def state_dict(env) -> dict:
    return {k: v.clone() if torch.is_tensor(v) else v for k, v in env.wind.state_dict().items()}
