"""taichi-insect: simulator and trainer for flapping-wing insect flight.

Reproduces and extends Lu et al., "Data-Driven Control of Insect Flapping Flight via
Deep Reinforcement Learning": Fourier wingbeats (Eqs 1-2), blade-element quasi-steady
aerodynamics with added mass and rotational circulation (Eqs 3-8), a rigid 6-DOF body
(Eqs 10-11), per-insect depth vision and PPO control.

Importing this package does not import or initialise Taichi; see `taichi_insect.backend`.
"""

__version__ = "0.1.0"
