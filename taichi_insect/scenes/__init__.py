"""Scenes and vision: obstacle scenes as data, the insect's depth camera, collisions, renders.

- `scene`: scene files (TOML) and the `Scene` they load into; `generators`: seeded
  procedural obstacles; `obstacles`: per-kind schema, packing and bounding boxes.
- `grid`: the uniform grid over obstacle bounds that keeps ray cost independent of the
  obstacle count.
- `camera`: `DepthCamera`, the per-insect depth image (N, 1, H, W) in a torch tensor.
- `collision`: body-vs-scene and ground contact per insect.
- `poses`: the pose interface the renderer takes (`InsectShapes`, `Trajectory`) and a
  kinematic stand-in flight; `render`: third-person frames, MP4 and depth mosaics.
- `bench`: the camera benchmark; `cli`: the `render`, `scene` and `bench camera` commands.
"""

from taichi_insect.scenes.scene import Scene, builtin_scene_names, load_scene, make_scene, scene_from_dict

__all__ = ["Scene", "builtin_scene_names", "load_scene", "make_scene", "scene_from_dict"]
