"""Evaluation: the policy runner, eval, the demo's swarm, export."""
