"""Column layout of the obstacle table and the id codes of the vision kernels (constants, and the
insect-code helpers).

Shared by the Taichi kernels (`sdf`, `raymarch`, `camera`, `render`) and the NumPy side
(`taichi_insect.scenes`); imports nothing, so the scene loader does not pull in Taichi.

Obstacle table: `kinds` (M,) int32, one of the kind codes below, and `params`
(M, N_PARAMS) float, world frame, metres and radians, columns per kind:

- SPHERE: centre x, y, z; radius.
- BOX: centre x, y, z; half sizes along its own x, y, z; yaw about world z (rad).
- CYLINDER (vertical, capped): base centre x, y, z (bottom cap); radius; height.
- OCYLINDER (oriented, capped): start x, y, z; end x, y, z; radius.
- CAPSULE: start x, y, z; end x, y, z; radius.
- TREE: base x, y, z; trunk height; trunk radius; canopy radius; branch count;
  branch length; branch radius; yaw. Trunk = vertical cylinder from the base, canopy =
  sphere centred on the trunk top, branches = capsules leaving the trunk at
  BRANCH_HEIGHT of its height, rising at BRANCH_ELEVATION, evenly spaced in azimuth
  from `yaw`.
- FLOWER: base x, y, z; stem height; stem radius; head radius; petal count; petal
  length; petal radius; yaw. Stem = vertical cylinder, head = sphere on the stem top,
  petals = capsules from the head centre outward, tilted up by PETAL_ELEVATION.
Unused columns are zero.
"""

SPHERE, BOX, CYLINDER, OCYLINDER, CAPSULE, TREE, FLOWER = range(7)
KIND_NAMES = ("sphere", "box", "cylinder", "oriented_cylinder", "capsule", "tree", "flower")
N_PARAMS = 10

MAX_BRANCHES = 6
MAX_PETALS = 8
BRANCH_HEIGHT = 0.55          # fraction of the trunk height where branches leave it
BRANCH_ELEVATION = 0.6108652381980153   # rad (35 deg) above horizontal
PETAL_ELEVATION = 0.2617993877991494    # rad (15 deg) above horizontal

# Instance-id codes written by the depth camera and the renderer (obstacles are 0..M-1).
MISS = -1
GROUND = -2
# The depth camera writes a hit on insect m's body as INSECT_ID0 - m (<= INSECT_ID0): every code
# below 0 is no obstacle, so whatever reads obstacle instances (ids >= 0) never indexes the obstacle
# table with an insect.
INSECT_ID0 = -3


def insect_id(m):
    """The id-image code of a hit on insect m (int or integer array)."""
    return INSECT_ID0 - m


def insect_of_id(code):
    """The insect index of an insect code (<= INSECT_ID0; int or integer array)."""
    return INSECT_ID0 - code

# Pixel classes of the third-person renderer's class image.
PIX_SKY, PIX_GROUND, PIX_OBSTACLE, PIX_BODY, PIX_WING = range(5)

BIG = 1.0e30
