"""The episode and reward columns of a training log row (scalars.csv, TensorBoard), as pure
functions of an iteration's episode records and mean reward terms.

charts/*: over the episodes that ended in the iteration (every rank's): mean return, length,
success, collision and termination rates, time to goal (s, of the episodes that reached it) and
their count; episodic/NAME: their mean raw term NAME per episode. rewards/NAME and
rewards/weighted_NAME: the mean raw term per control step over the rollout, and that times its
weight. No episode ended: NaN (count 0).
"""

from __future__ import annotations

import torch

RATES = ("charts/episodic_return", "charts/episodic_length", "charts/success_rate", "charts/collision_rate",
         "charts/termination_rate", "charts/time_to_goal_s")


def episode_columns(episodes: list, reward_names) -> dict:
    """The charts/ and episodic/ columns of a list of EpisodeTracker records."""
    if not episodes:
        row = {k: float("nan") for k in RATES}
        row["charts/episodes"] = 0
        row.update({f"episodic/{name}": float("nan") for name in reward_names})
        return row
    cat = {k: torch.cat([e[k] for e in episodes]) for k in episodes[0] if k != "index"}
    ttg = cat["time_to_goal_s"][~torch.isnan(cat["time_to_goal_s"])]
    row = {"charts/episodic_return": float(cat["return"].mean()),
           "charts/episodic_length": float(cat["length"].double().mean()),
           "charts/success_rate": float(cat["success"].double().mean()),
           "charts/collision_rate": float(cat["collision"].double().mean()),
           "charts/termination_rate": float(cat["terminated"].double().mean()),
           "charts/time_to_goal_s": float(ttg.mean()) if len(ttg) else float("nan"),
           "charts/episodes": int(len(cat["return"]))}
    for i, name in enumerate(reward_names):
        row[f"episodic/{name}"] = float(cat["terms"][:, i].mean())
    return row


def reward_columns(mean_terms: torch.Tensor, weights: torch.Tensor, reward_names) -> dict:
    """rewards/NAME and rewards/weighted_NAME of the (R,) mean raw terms and (R,) weights."""
    raw, weighted = mean_terms.tolist(), (mean_terms * weights).tolist()  # two host copies, not 2R
    row = {}
    for i, name in enumerate(reward_names):
        row[f"rewards/{name}"] = raw[i]
        row[f"rewards/weighted_{name}"] = weighted[i]
    return row
