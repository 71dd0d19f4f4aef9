"""Write the SYNTHETIC reference trajectories of the `track` task (package data).

Generated from published flight statistics (../shared/reference/species-data.md), not
from recordings:
- hoverfly (Eristalis): hovering bouts of 0.3 s alternating with forward flight at
  0.5 m/s (advance ratio 0.08 +/- 0.02, Le Roy et al. 2025), a gentle 0.2 m lateral
  weave; 2.0 s.
- morpho (M. helenor): flap-glide intermittency (Le Roy et al. 2021): flapping phases
  climbing at 13 deg, glide phases of 0.35 s descending at 15 deg, 25 % of the time
  gliding, forward speed 1.5 m/s (estimate); 6.0 s.
Usage: python tools/make_reference_trajectories.py [OUT_DIR]
"""

import math
import sys
from pathlib import Path

import numpy as np


def hoverfly(dt=0.01, seconds=2.0):
    t = np.arange(0.0, seconds + 1e-9, dt)
    bout = (np.floor(t / 0.3) % 2 == 0)  # hover, forward, hover, ...
    u = np.where(bout, 0.0, 0.5)
    x = np.cumsum(u) * dt
    y = 0.2 * np.sin(2 * np.pi * t / seconds)
    z = 0.05 * np.sin(2 * np.pi * t / 1.0)
    return t, np.stack([x, y, z], 1)


def morpho(dt=0.02, seconds=6.0, speed=1.5):
    t = np.arange(0.0, seconds + 1e-9, dt)
    cycle = 1.4  # 1.05 s flapping + 0.35 s gliding: 25 % gliding
    gliding = (t % cycle) >= 1.05
    angle = np.where(gliding, -math.radians(15.0), math.radians(13.0))
    x = np.cumsum(speed * np.cos(angle)) * dt
    z = np.cumsum(speed * np.sin(angle)) * dt
    return t, np.stack([x, np.zeros_like(x), z], 1)


def write(path, t, p, note):
    lines = [f"# SYNTHETIC reference trajectory: {note}", "time_s,x_m,y_m,z_m"]
    lines += [f"{a:.4f},{b:.5f},{c:.5f},{d:.5f}" for a, (b, c, d) in zip(t, p)]
    Path(path).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "taichi_insect/data/trajectories")
    out.mkdir(parents=True, exist_ok=True)
    write(out / "hoverfly_synthetic.csv", *hoverfly(),
          "hovering bouts and forward flight at 0.5 m/s (Le Roy et al. 2025 statistics)")
    write(out / "morpho_synthetic.csv", *morpho(),
          "flap-glide, climb 13 deg, glide 15 deg, 25 % gliding (Le Roy et al. 2021 statistics)")
