"""Non-learned controllers with the Policy interface of the eval runner (`act(obs, stochastic,
generator)` -> (N, A) actions): the floor a learned policy's figures must beat. They read the env's
state directly; they import only rl/env (and the physics below it).

- `TrackingController` (tracking_controller.py): a cascade around the hover trim: position PD with
  velocity feed-forward, the thrust pointed by the body's tilt (attitude.py), tilt PD, allocation
  through the control effectiveness measured from the model (effectiveness.py, allocation.py);
  gains from bandwidths (gains.py).
- `HoldController` (hold_controller.py): that cascade holding the reference attitude's heading
  too, through the `steering` actions' feathering biases: the `recover` task's baseline.
- `ConstantTrim` (constant_trim.py): the trim action every step.
"""

from taichi_insect.rl.baselines.constant_trim import ConstantTrim
from taichi_insect.rl.baselines.gains import CascadeGains
from taichi_insect.rl.baselines.hold_controller import HoldController, HoldGains
from taichi_insect.rl.baselines.tracking_controller import TrackingController

__all__ = ["CascadeGains", "ConstantTrim", "HoldController", "HoldGains", "TrackingController"]
