"""Batched insect simulator: state in torch tensors, physics in one Taichi launch per step.

State lives in contiguous torch tensors on the simulator's device, insect index first,
passed to the kernels as ndarrays (no copies; on CUDA the same device memory):
- state (N, 13): position (world, m), quaternion (w, x, y, z) body->world, velocity
  (world, m/s), angular velocity (body, rad/s). Columns in kernels/layout.py.
- wingbeat (N, 2, 10) float64 whatever the backend's precision (the phase accumulates in it,
  kernels/wingbeat.py PHASE_WRAP): per side (0 left, 1 right): phase (wingbeats), amplitude
  from/to (rad), frequency from/to (Hz), commanded amplitude (rad) and frequency (Hz),
  stroke-mean offset from/to/commanded (rad).
- diag (N, 21): last substep's acceleration (world, m/s^2), angular acceleration (body,
  rad/s^2), aerodynamic force (world, N) and torque (body, N m), force and torque
  averaged over the last control interval, and (coupled dynamics) the aerodynamic,
  inertial and positive total wing power averaged over it (W).
- species_id (N,) int32; free (N,) int32 (0 = tethered); time (N,) float64 (s).
- air (N, 15): the air at each insect's centre of mass at the next interval's start (world;
  kernels/layout.py AIR_*): velocity (m/s), its gradient d u_i / d x_j (1/s) and its local rate
  (m/s^2), set by `set_air` from a wind field (taichi_insect/wind/) before each interval; the
  coupled step carries it over the wings and the interval to first order; `wind` (N, 3) is its
  velocity part. Built uniform from the constructor's `wind`.
- external (N, 6): extra force (world, N) and torque (body, N m), default zero.
- inflow (N, 3): the induced velocity of the air at the stroke disk (body, m/s), flight
  dynamics v3's induced flow (physics/flow_terms.py): at reset the wake that carries the weight
  at the reset velocity (flow_terms.rest_wake), zero without that term.
Species parameters live apart in a `SpeciesTable` indexed by species id: `table` (NumPy float64)
and `tables` (the kernels' torch copies), read by the kernels at row table_row[i] for insect i.
- body_variation (N, 3) float64: each insect's mass, inertia and wing factors (1 = the species as
  tabulated; physics/body_variation.py), set by `set_body_variation`. Until a factor differs
  from 1, `tables` hold one row per species and table_row is species_id; from then on `tables`
  hold one row per insect (N, ...) and table_row is arange(N) (`species_tables` keeps the
  species' rows, `reference_table` gives the float64 twin). species_id always names the species.
"""

from __future__ import annotations

import numpy as np
import torch

from taichi_insect import backend
from taichi_insect.kernels import layout as L
from taichi_insect.physics import body_variation, flow_terms
from taichi_insect.physics.frames import euler_from_quat, quat_from_euler
from taichi_insect.physics.frames import quat_to_matrix as frames_quat_to_matrix
from taichi_insect.physics.kinematics import (
    AMP_CMD,
    AMP_FROM,
    AMP_TO,
    FEATHER_CMD,
    FREQ_CMD,
    FREQ_FROM,
    FREQ_TO,
    N_WB_STATE,
    OFF_CMD,
    PHASE,
    PLANE_CMD,
    VARIANTS,
)
from taichi_insect.physics.species import Species, load_species
from taichi_insect.physics.species_table import SpeciesTable

MODELS = {"qs": 0, "qs_am": 1, "full": 2, "qsm": 3}  # kernels/aero.py MODELS (checked by a test)
DYNAMICS = ("coupled", "rigid")
GRAVITY = 9.80665


class Simulator:
    """N insects of one or more species flying in the air of `set_air` (uniform wind by default).

    species: list of species (names, paths or Species); species_id: (N,) index into it.
    model: "full" | "qs" | "qs_am" | "qsm" (aerodynamic terms; qsm: taichi_insect/physics/qsm.py);
    kinematics: "fourier" | "cosine".
    control_wingbeats: control interval in baseline wingbeats (one `step`).
    latches_per_wingbeat: 1 (commands take effect at each wingbeat start, the paper's) or
    2 (at mid-beat too); one number or one per species.
    blade_elements / substeps_per_wingbeat / aero override the species' settings;
    wings=False simulates bare bodies (no aerodynamic force).
    dynamics: "coupled" (flight dynamics v2, kernels/coupled.py: body and massive wings as one
    multibody system, added mass coupled to the body's acceleration, second-order ROS2 steps)
    or "rigid" (the first milestone's step, kernels/step.py: a rigid body under the summed
    wing loads, massless wings, forces frozen over each substep; kept so that the policies
    trained on it fly on the physics they learned).
    terms: flight dynamics v3's flow terms (physics/flow_terms.py: impulse_added_mass,
    body_drag, induced_flow; flow_terms.V3 all three), coupled dynamics only; () is v2.
    Each insect's mass, inertia and wing size may be scaled (`set_body_variation`, domain
    randomisation; physics/body_variation.py).
    """

    def __init__(self, species, species_id, *, model="full", kinematics="fourier",
                 control_wingbeats=1.0, wind=(0.0, 0.0, 0.0), gravity=GRAVITY,
                 precision=None, arch=None, blade_elements=None, substeps_per_wingbeat=None,
                 aero=None, wings=True, latches_per_wingbeat=1, dynamics="coupled", terms=()):
        if dynamics not in DYNAMICS:
            raise ValueError(f"dynamics {dynamics!r} unknown; allowed: {', '.join(DYNAMICS)}")
        self.dynamics = dynamics
        self.terms = tuple(terms)
        self.terms_mask = flow_terms.mask(self.terms)
        if self.terms_mask and dynamics != "coupled":
            raise ValueError(f"flow terms {', '.join(self.terms)} need the coupled dynamics, "
                             f"not {dynamics!r}")
        if model not in MODELS:
            raise ValueError(f"model {model!r} unknown; allowed: {', '.join(MODELS)}")
        if kinematics not in VARIANTS:
            raise ValueError(f"kinematics {kinematics!r} unknown; allowed: {', '.join(VARIANTS)}")
        self.config = backend.ensure(precision=precision, arch=arch)
        self.device = torch.device(self.config.torch_device)
        self.dtype = self.config.torch_dtype
        self.species = [s if isinstance(s, Species) else load_species(s) for s in species]
        self.table = SpeciesTable.build(self.species, control_wingbeats, blade_elements,
                                        substeps_per_wingbeat, aero, latches_per_wingbeat)
        if not wings:  # a bare body: no aerodynamic force (tests of the integrator)
            self.table.body[:, L.N_PAIRS] = 0
        ids = torch.as_tensor(np.asarray(species_id), dtype=torch.int32)
        if ids.ndim != 1 or len(ids) == 0:
            raise ValueError("species_id must be a non-empty 1-D array")
        if int(ids.min()) < 0 or int(ids.max()) >= len(self.species):
            raise ValueError(f"species_id must lie in [0, {len(self.species) - 1}]")
        self.model, self.model_id = model, MODELS[model]
        self.kinematics, self.variant = kinematics, VARIANTS[kinematics]
        self.gravity = float(gravity)
        n = len(ids)
        self.n = n
        self.loop_stride = self.config.loop_stride(n)  # the kernels' slots per insect (backend)
        kw = dict(device=self.device, dtype=self.dtype)
        self.species_id = ids.to(self.device).contiguous()
        self.free = torch.ones(n, dtype=torch.int32, device=self.device)
        self.state = torch.zeros(n, L.N_STATE, **kw)
        self.wingbeat = torch.zeros(n, 2, N_WB_STATE, dtype=torch.float64, device=self.device)
        self.diag = torch.zeros(n, L.N_DIAG, **kw)
        self.time = torch.zeros(n, dtype=torch.float64, device=self.device)
        self.rescued = 0
        """Insect-intervals rerun with the rescaled Schur inverse (advance; kernels/block_solve.py
        factor_blocks): a float32 body light and small enough that its inertia's determinant
        underflowed."""
        self.air = torch.zeros(n, L.N_AIR, **kw)
        self.air[:, L.AIR_U:L.AIR_U + 3] = torch.as_tensor(np.asarray(wind, float), **kw)
        self.external = torch.zeros(n, 6, **kw)  # force (world, N), torque (body, N m)
        self.inflow = torch.zeros(n, 3, **kw)  # induced velocity at the stroke disk (body, m/s)
        self.tables = {k: torch.as_tensor(getattr(self.table, k), **kw).contiguous()
                        for k in ("body", "pair", "coeff", "elem")}
        self.species_tables = dict(self.tables)  # the species' rows (S, ...), the same tensors until
        self.table_row = self.species_id  # set_body_variation makes `tables` one row per insect
        self.body_variation = torch.ones(n, len(body_variation.FACTORS), dtype=torch.float64,
                                         device=self.device)
        for s in range(len(self.species)):
            self.set_time_step(s, self.table.dt(s))
        self.control_period = torch.tensor([self.table.control_period(s) for s in range(len(self.species))],
                                           dtype=torch.float64, device=self.device)[self.species_id.long()]
        self._baseline = self._baseline_commands()
        # per species for the reset's wake: induced flow on, weight, stroke amplitude, disk radius, density
        self._wake_species = np.array([[s.induced_flow, s.mass_kg * self.gravity, s.baseline_amplitude_rad,
                                        s.stroke_disk_radius_m, s.air_density] for s in self.species], float)
        self.reset()

    # ------------------------------------------------------------------ set-up
    def set_time_step(self, species_index: int, dt_s: float):
        """Set species species_index's substep (s) in the kernels' table: DT in the table's
        precision and DT_LO the rest, so that the phase advances by the float64 step. Per species
        (a body variation keeps the wingbeat): with per-insect rows, every insect of the species."""
        body = self.species_tables["body"]
        body[species_index, L.DT] = float(dt_s)
        body[species_index, L.DT_LO] = float(dt_s) - float(body[species_index, L.DT])
        if self.per_insect_tables:
            rows = self.species_id == species_index
            self.tables["body"][rows, L.DT] = body[species_index, L.DT]
            self.tables["body"][rows, L.DT_LO] = body[species_index, L.DT_LO]

    # ------------------------------------------------------------------ body variation
    def set_body_variation(self, which, mass=None, inertia=None, wing=None):
        """Give the insects `which` selects ((N,) bool mask, an index or (M,) distinct indices)
        bodies scaled by the factors mass, inertia, wing (physics/body_variation.py says what each
        scales): each a number or (M,) in body_variation.FACTOR_RANGE, 1 the species as tabulated,
        None keeping the insect's current factor. Factors apply to the species' rows (they do not
        compound); the other insects' rows are unchanged. A factor that is not finite or lies
        outside the range raises ValueError naming it, with nothing changed. Call it before the
        reset that starts the episode: the reset's rest wake carries the varied weight.
        On first use with a factor other than 1, `tables` become one row per insect (module doc)."""
        idx = self._insect_index(which)
        given = (mass, inertia, wing)
        new = self.body_variation[idx.to(self.device)].cpu().numpy().copy()
        for k, (name, value) in enumerate(zip(body_variation.FACTORS, given)):
            if value is not None:
                new[:, k] = body_variation.checked_factors(name, value, len(idx))
        if not self.per_insect_tables and (new == 1.0).all():
            return  # still the species' rows everywhere
        sid = self.species_id.long()[idx.to(self.device)]
        base = [self.species_tables[k][sid].double() for k in ("body", "pair", "elem")]
        rows = body_variation.scaled_rows(*base, *new.T)
        if not self.per_insect_tables:
            every = self.species_id.long()
            self.tables = {k: v[every].contiguous() for k, v in self.species_tables.items()}
            self.table_row = torch.arange(self.n, dtype=torch.int32, device=self.device)
        at = idx.to(self.device)
        for k, r in zip(("body", "pair", "elem"), rows):
            self.tables[k][at] = r.to(self.dtype)
        self.body_variation[at] = torch.as_tensor(new, dtype=torch.float64, device=self.device)

    @property
    def per_insect_tables(self) -> bool:
        """Whether `tables` hold one row per insect (after a body variation) or one per species."""
        return self.table_row is not self.species_id

    def restore_body_variation(self, variation):
        """Set every insect's factors from `variation` (N, 3) (mass, inertia, wing), a snapshot of
        `body_variation` (for instance an environment's saved state); checked as set_body_variation."""
        v = torch.as_tensor(variation, dtype=torch.float64).cpu()
        if tuple(v.shape) != (self.n, len(body_variation.FACTORS)):
            raise ValueError(f"restore_body_variation: variation must have shape ({self.n}, "
                             f"{len(body_variation.FACTORS)}); got {tuple(v.shape)}")
        self.set_body_variation(torch.arange(self.n), *v.T)

    def _insect_index(self, which) -> torch.Tensor:
        """(M,) int64 CPU indices of the insects `which` names: an (N,) bool mask, an index or
        distinct indices in [0, N)."""
        t = torch.as_tensor(which).cpu()
        if t.numel() == 0 and t.dtype != torch.bool:
            return torch.zeros(0, dtype=torch.long)
        if t.dtype == torch.bool:
            if tuple(t.shape) != (self.n,):
                raise ValueError(f"a mask must have shape ({self.n},); got {tuple(t.shape)}")
            return torch.nonzero(t).flatten()
        if t.is_floating_point() or t.is_complex():
            raise ValueError(f"insects are named by a bool mask or integer indices; got {t.dtype}")
        idx = t.long().reshape(-1)
        if len(idx) and (int(idx.min()) < 0 or int(idx.max()) >= self.n):
            raise ValueError(f"insect indices must lie in [0, {self.n - 1}]")
        if len(torch.unique(idx)) != len(idx):
            raise ValueError("insect indices must be distinct")
        return idx

    def trim_command(self):
        """(N, 2) amplitude (rad) and (N, 2) frequency (Hz): each species' baseline (new tensors)."""
        return tuple(torch.as_tensor(t, device=self.device).clone() for t in self._baseline)

    def _baseline_commands(self):
        """The species' baseline amplitude and frequency per insect, (N, 2) NumPy arrays in the
        backend's precision, built once (each amplitude is a peak-to-peak search over a cycle)."""
        amp = torch.tensor([s.baseline_amplitude_rad for s in self.species], dtype=self.dtype)
        freq = torch.tensor([s.baseline_frequency_hz for s in self.species], dtype=self.dtype)
        sid = self.species_id.long().cpu()
        return (amp[sid][:, None].expand(-1, 2).contiguous().numpy(),
                freq[sid][:, None].expand(-1, 2).contiguous().numpy())

    def reset(self, mask=None, position=None, pitch=None, roll=None, yaw=None, velocity=None,
              phase=None, amplitude=None, frequency=None, tethered=None):
        """Reset insects where mask (N,) bool is true (all if None).

        position (N, 3) m; roll/pitch/yaw (N,) rad (pitch nose up; default the species'
        flight pitch); velocity (N, 3) m/s; phase (N,) wingbeats; amplitude/frequency
        (N, 2) rad/Hz (default baseline); tethered (N,) bool.
        """
        idx = torch.arange(self.n, device=self.device) if mask is None else \
            torch.nonzero(torch.as_tensor(mask, device=self.device)).flatten()
        if len(idx) == 0:
            return
        sel = idx.cpu().numpy()
        sid = self.species_id.cpu().numpy()[sel]

        def pick(x, default):
            if x is None:
                return np.asarray(default, float)
            x = x.detach().cpu().double().numpy() if torch.is_tensor(x) else np.asarray(x, float)
            return x[sel] if x.shape[:1] == (self.n,) else x

        base_pitch = np.array([s.body_pitch_rad for s in self.species])[sid]
        quat = quat_from_euler(pick(roll, np.zeros(len(sel))), pick(pitch, base_pitch),
                               pick(yaw, np.zeros(len(sel))))
        st = np.zeros((len(sel), L.N_STATE))
        st[:, L.PX:L.PZ + 1] = pick(position, np.zeros((len(sel), 3)))
        st[:, L.QW:L.QZ + 1] = quat
        st[:, L.VX:L.VZ + 1] = pick(velocity, np.zeros((len(sel), 3)))
        amp0, freq0 = (t[sel] for t in self._baseline)
        amp = pick(amplitude, amp0) * np.ones((len(sel), 2))
        freq = pick(frequency, freq0) * np.ones((len(sel), 2))
        wb = np.zeros((len(sel), 2, N_WB_STATE))
        wb[..., PHASE] = pick(phase, np.zeros(len(sel)))[:, None]
        for col in (AMP_FROM, AMP_TO, AMP_CMD):
            wb[..., col] = amp
        for col in (FREQ_FROM, FREQ_TO, FREQ_CMD):
            wb[..., col] = freq
        kw = dict(device=self.device, dtype=self.dtype)
        self.state[idx] = torch.as_tensor(st, **kw)
        self.wingbeat[idx] = torch.as_tensor(wb, dtype=torch.float64, device=self.device)
        self.diag[idx] = 0.0
        wind = self.wind[idx].detach().cpu().double().numpy()
        self.inflow[idx] = torch.as_tensor(self._rest_wake(sel, quat, st[:, L.VX:L.VZ + 1], wind), **kw)
        self.time[idx] = 0.0
        if tethered is not None:
            teth = torch.as_tensor(pick(tethered, np.zeros(len(sel))) > 0.5)
            self.free[idx] = (~teth).to(torch.int32).to(self.device)

    def settle_wake(self, index):
        """Restart the wake of the insects `index` ((M,) int) from rest, as a reset does, at their
        current attitude, velocity and air (for a caller that set their air after the reset)."""
        idx = torch.as_tensor(index, device=self.device).long().flatten()
        if len(idx) == 0:
            return
        st = self.state[idx].detach().cpu().double().numpy()
        wind = self.wind[idx].detach().cpu().double().numpy()
        wake = self._rest_wake(idx.cpu().numpy(), st[:, L.QW:L.QZ + 1], st[:, L.VX:L.VZ + 1], wind)
        self.inflow[idx] = torch.as_tensor(wake, device=self.device, dtype=self.dtype)

    def _rest_wake(self, sel, quat, velocity, wind):
        """(n, 3) the wake that carries each insect's weight (body coordinates, m/s) for insects
        sel (n,) at attitudes quat (n, 4), world velocities (n, 3) in the wind (n, 3) (world m/s);
        zero where the species does not fly the induced flow or this simulator lacks it. The
        weight follows the insect's mass factor and the disk's radius its wing factor."""
        out = np.zeros((len(sel), 3))
        if "induced_flow" not in self.terms:
            return out
        on, weight, phi, radius, rho = self._wake_species[self.species_id.cpu().numpy()[sel]].T
        if not on.any():
            return out
        factors = self.body_variation[torch.as_tensor(sel, device=self.device)].cpu().numpy()
        weight, radius = weight * factors[:, 0], radius * factors[:, 2]
        rot_t = np.swapaxes(frames_quat_to_matrix(quat), -1, -2)
        u_free = np.einsum("nij,nj->ni", rot_t, wind - velocity)
        down = np.einsum("nij,j->ni", rot_t, np.array([0.0, 0.0, -1.0]))
        wake = flow_terms.rest_wake(weight, u_free, down, phi, radius, rho)
        return np.where(on[:, None] > 0.5, wake, 0.0)

    @property
    def wind(self) -> torch.Tensor:
        """(N, 3) world m/s: the air's velocity at each insect (a view of `air`)."""
        return self.air[:, L.AIR_U:L.AIR_U + 3]

    def set_air(self, velocity, gradient=None, rate=None):
        """The air at each insect for the next interval (world frame): velocity (N, 3) or (3,) m/s,
        its gradient (N, 3, 3) d u_i / d x_j in 1/s and its local rate (N, 3) d u / d t in m/s^2
        (None: zero), sampled at the insects' centres of mass now (a wind field's `sample`). The
        rigid step (v1) reads the velocity only. Non-finite values are refused (ValueError)."""
        kw = dict(device=self.device, dtype=torch.float64)
        parts = [(velocity, (3,), L.AIR_U, "velocity"), (gradient, (3, 3), L.AIR_GRAD, "gradient"),
                 (rate, (3,), L.AIR_RATE, "rate")]
        rows = torch.zeros(self.n, L.N_AIR, **kw)
        for value, shape, col, name in parts:
            if value is None:
                continue
            v = torch.as_tensor(value, **kw)
            if tuple(v.shape) == shape:
                v = v.expand(self.n, *shape)
            if tuple(v.shape) != (self.n, *shape):
                raise ValueError(f"set_air: {name} must have shape {shape} or ({self.n}, "
                                 f"{', '.join(map(str, shape))}); got {tuple(v.shape)}")
            if not bool(torch.isfinite(v).all()):
                raise ValueError(f"set_air: {name} must be finite everywhere")
            size = 9 if name == "gradient" else 3
            rows[:, col:col + size] = v.reshape(self.n, size)
        self.air.copy_(rows.to(self.dtype))

    def park(self, mask):
        """Park the insects where mask (N,) bool at the origin, at rest, level (their state
        zeroed, a unit quaternion), keeping the batch finite until they are reset; the others'
        state is untouched."""
        mask = torch.as_tensor(mask, device=self.device)
        self.state[mask] = torch.nan_to_num(self.state[mask], nan=0.0) * 0.0
        self.state[mask, L.QW] = 1.0
        self.inflow[mask] = 0.0

    def finite(self) -> torch.Tensor:
        """(N,) bool: the insects whose state (and induced velocity) is finite in every column."""
        return torch.isfinite(self.state).all(-1) & torch.isfinite(self.inflow).all(-1)

    # ------------------------------------------------------------------ the step
    def set_commands(self, amplitude=None, frequency=None, stroke_offset=None, stroke_plane=None,
                     feathering=None):
        """Commanded amplitude (N, 2) rad, frequency (N, 2) Hz and stroke-mean offset (N, 2)
        rad (the extended action space; positive shifts the stroke toward the tail), stroke-plane
        inclination (N, 2) rad (added to each pair's stroke_plane_deg, about the body's y axis)
        and feathering bias (N, 2) rad (added to the rotation angle), latched at each side's
        next wingbeat (or half-beat, with latches_per_wingbeat = 2)."""
        kw = dict(device=self.device, dtype=torch.float64)
        if amplitude is not None:
            self.wingbeat[..., AMP_CMD] = torch.as_tensor(amplitude, **kw)
        if frequency is not None:
            self.wingbeat[..., FREQ_CMD] = torch.as_tensor(frequency, **kw)
        if stroke_offset is not None:
            self.wingbeat[..., OFF_CMD] = torch.as_tensor(stroke_offset, **kw)
        if stroke_plane is not None:
            self.wingbeat[..., PLANE_CMD] = torch.as_tensor(stroke_plane, **kw)
        if feathering is not None:
            self.wingbeat[..., FEATHER_CMD] = torch.as_tensor(feathering, **kw)

    def advance(self):
        """Run one control interval of physics for every insect (one kernel launch). With the coupled
        dynamics, an interval in which an insect went non-finite is run again for every insect with
        the Schur complements rescaled (kernels/block_solve.py factor_blocks: in float32 the fruit fly's
        inertia has a determinant near the smallest normal number, and a lighter randomised body
        underflows it), and only the insects that went non-finite take the rerun's result: the
        others' are bit for bit the plain step's. Counted in `rescued`."""
        if self.dynamics == "coupled":
            from taichi_insect.kernels.coupled import step_insects_coupled as step_insects
        else:
            from taichi_insect.kernels.step import step_insects

        t = self.tables
        args = (self.state, self.wingbeat, self.diag, self.table_row, self.free,
                t["body"], t["pair"], t["coeff"], t["elem"], self.air, self.external)
        if self.dynamics == "coupled":
            before = self._written()
            step_insects(*args, self.inflow, self.variant, self.model_id, self.gravity, self.model == "qsm",
                         self.loop_stride, self.terms_mask, False)
            bad = ~self.finite()
            if bool(bad.any()):  # a Schur complement's determinant underflowed (kernels/block_solve.py)
                first = self._written()
                self._restore(before)
                step_insects(*args, self.inflow, self.variant, self.model_id, self.gravity,
                             self.model == "qsm", self.loop_stride, self.terms_mask, True)
                self._restore(first, rows=~bad)
                self.rescued += int(bad.sum())
        else:
            step_insects(*args, self.variant, self.model_id, self.gravity, self.model == "qsm",
                         self.loop_stride)
        self.time += self.control_period

    def _step_outputs(self) -> tuple:
        """The arrays the coupled step writes: state, wingbeat, diag, inflow."""
        return self.state, self.wingbeat, self.diag, self.inflow

    def _written(self) -> tuple:
        """Clones of `_step_outputs`."""
        return tuple(x.clone() for x in self._step_outputs())

    def _restore(self, saved: tuple, rows=None):
        """Copy `_written`'s clones back, into every insect's rows or those `rows` (N,) bool selects."""
        for x, y in zip(self._step_outputs(), saved):
            if rows is None:
                x.copy_(y)
            else:
                x[rows] = y[rows]

    def step(self, amplitude=None, frequency=None, stroke_offset=None):
        """Apply wing commands, then advance one control interval."""
        self.set_commands(amplitude, frequency, stroke_offset)
        self.advance()

    # ------------------------------------------------------------------ accessors
    @property
    def position(self):
        return self.state[:, L.PX:L.PZ + 1]

    @property
    def quaternion(self):
        return self.state[:, L.QW:L.QZ + 1]

    @property
    def velocity(self):
        return self.state[:, L.VX:L.VZ + 1]

    @property
    def angular_velocity(self):
        return self.state[:, L.WX:L.WZ + 1]

    @property
    def acceleration(self):
        return self.diag[:, L.AX:L.AZ + 1]

    @property
    def mean_force(self):
        return self.diag[:, L.MFX:L.MFZ + 1]

    @property
    def mean_torque(self):
        return self.diag[:, L.MTX:L.MTZ + 1]

    @property
    def mean_power(self):
        """(N, 3) aerodynamic, inertial and positive total wing power (W), interval means."""
        return self.diag[:, L.P_AERO:L.P_POSITIVE + 1]

    def body_angles(self):
        """(N, 3) roll, pitch (nose up), yaw in rad, as a NumPy array."""
        return euler_from_quat(self.quaternion.detach().cpu().double().numpy())

    def weights(self):
        """(N,) weight of each insect (N), float64 on the CPU: its species' times its mass factor."""
        m = torch.tensor([s.mass_kg for s in self.species], dtype=torch.float64)
        return m[self.species_id.long().cpu()] * self.gravity * self.body_variation[:, 0].cpu()

    def reference_table(self):
        """(SpeciesTable, rows (N,) int array): the float64 twin of the kernels' tables and the
        row each insect reads: `table` and species_id, or with per-insect rows (set_body_variation)
        a per-insect table built from `table` and body_variation, and arange(N)."""
        if not self.per_insect_tables:
            return self.table, self.species_id.cpu().numpy()
        sid = self.species_id.cpu().numpy()
        return body_variation.per_insect_table(self.table, sid, self.body_variation.cpu().numpy()), \
            np.arange(self.n)

    def reference_step(self):
        """The same control interval computed by the float64 NumPy reference (no side effects)."""
        from taichi_insect.physics import reference, reference_coupled

        table, rows = self.reference_table()
        args = (*self.numpy_state(), rows, self.free.cpu().numpy(), table,
                self.air.cpu().double().numpy(), self.external.cpu().double().numpy(), self.variant,
                self.model_id, self.gravity)
        if self.dynamics != "coupled":
            return reference.step(*args)
        inflow = self.inflow.detach().cpu().double().numpy()
        return reference_coupled.step(*args, inflow=inflow, terms=self.terms_mask)

    def numpy_state(self):
        """Copies of (state, wingbeat, diag) as float64 NumPy arrays."""
        return tuple(x.detach().cpu().double().numpy().copy() for x in (self.state, self.wingbeat, self.diag))
