"""Taichi kernels and their helper functions.

Modules here import only taichi (and small constants of this package), never torch or
gymnasium. Kernels are module-level pure functions of their ndarray arguments; the
helpers (`@ti.func`) are named after the math they compute. Call
`taichi_insect.backend.init()` before launching any kernel.
"""
