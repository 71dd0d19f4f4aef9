"""A float32 fruit fly lighter than tabulated (Simulator.advance's rerun, kernels/block_solve.py
factor_blocks): the body's inertia about its centre of mass has a determinant near float32's
smallest normal number (about 1.6e-38 kg^3 m^6 for the fruit fly), and a mass factor of 0.9 takes
it below, where it is flushed to zero and the plain step turns the insect non-finite. The step is
then run again with the Schur complements rescaled by a power of two: the light fly flies on, close
to a slightly heavier one that never underflowed, and the insects beside it keep the plain step's
result bit for bit."""

import numpy as np

from taichi_insect.physics.simulator import Simulator

FLY = "taichi_insect/data/species/drosophila.toml"


def fly(masses, inertias=None):
    n = len(masses)
    sim = Simulator([FLY] * n, np.zeros(n, int), control_wingbeats=1.0, dynamics="coupled", precision="f32")
    sim.set_body_variation(np.arange(n), mass=np.asarray(masses, float),
                           inertia=np.ones(n) if inertias is None else np.asarray(inertias, float))
    sim.reset(pitch=np.full(n, 0.6))
    return sim


def test_a_light_fruit_fly_is_rerun_with_the_rescaled_inverse_and_its_neighbours_are_untouched(f32):
    mixed = fly([1.0, 0.9, 0.91, 0.95], [1.0, 1.0, 1.0, 0.95])
    alone = fly([1.0, 0.91, 0.95], [1.0, 1.0, 0.95])
    for _ in range(3):
        mixed.advance()
        alone.advance()
    assert bool(mixed.finite().all()) and mixed.rescued >= 1 and alone.rescued == 0
    # the rows that never underflowed: bit for bit as when flown without the light fly
    for got, want in ((0, 0), (2, 1), (3, 2)):
        assert np.array_equal(mixed.state[got].numpy(), alone.state[want].numpy())
        assert np.array_equal(mixed.wingbeat[got].numpy(), alone.wingbeat[want].numpy())
        assert np.array_equal(mixed.diag[got].numpy(), alone.diag[want].numpy())
    # the rescued fly against a 1 % heavier one (which never underflowed): the same flight within
    # a few percent of its motion after three wingbeats
    light, heavier = mixed.state[1].double().numpy(), mixed.state[2].double().numpy()
    start = fly([0.9]).state[0].double().numpy()
    moved = np.linalg.norm(heavier[0:3] - start[0:3])
    assert moved > 0 and np.linalg.norm(light[0:3] - heavier[0:3]) < 0.05 * moved
    speed = np.linalg.norm(heavier[7:10])
    assert np.linalg.norm(light[7:10] - heavier[7:10]) < 0.05 * speed


def test_the_env_counts_the_rescued_insects_and_keeps_them_flying(f32):
    """A light fruit fly in the vector env (its mass factor set to 0.9 after the reset) is rerun,
    counted in info["counts"]["rescued"], and neither diverges nor ends its episode."""
    import torch

    from taichi_insect.rl.env.config import EnvConfig
    from taichi_insect.rl.env.vector_env import InsectVectorEnv

    env = InsectVectorEnv(EnvConfig().replace(task="hover", species=["drosophila"], num_envs=2, seed=4))
    env.reset(seed=4)
    env.sim.set_body_variation(np.array([1]), mass=np.array([0.9]), inertia=np.array([1.0]))
    for _ in range(3):
        _, _, terminated, truncated, info = env.step(torch.as_tensor(env.trim_action).clone())
        assert not bool((terminated | truncated).any())
    assert info["counts"]["rescued"] >= 1 and info["counts"]["diverged"] == 0
    assert bool(env.sim.finite().all())
