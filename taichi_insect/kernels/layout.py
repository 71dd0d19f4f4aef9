"""Column layout of the species table and the per-insect state (plain constants).

Shared by the Taichi kernels and the Python/NumPy side; imports nothing.

Species table (float arrays, species index first):
- body (S, N_BODY): columns below.
- pair (S, 2, N_PAIR): per wing pair: hinge of the left wing (body frame, m, relative to
  the centre of mass), stroke-plane angle eta0 (rad), number of blade elements, active.
- coeff (S, 2, 3, 17): Fourier series [a0, a_1..a_8, b_1..b_8] (rad) of stroke,
  deviation and rotation per pair.
- elem (S, 2, K, N_ELEM): per blade element r (m), dr (m), chord (m), x_mid (m);
  padding elements have dr = 0.
"""

# body columns
MASS, IXX, IYY, IZZ, AMP_B, TAU, GAMMA, C_PA, C_D0, C_R, RHO, DT, STEPS, N_PAIRS = range(14)
SCALED0 = 14  # 14, 15, 16: stroke, deviation, rotation scale with A / A_b (1) or not (0)
F_BASE = 17   # baseline frequency (Hz)
C_AM = 18     # added-mass coefficient (1 = Sedov flat plate)
LATCHES = 19  # command latches per wingbeat (1: at each wingbeat start; 2: also at mid-beat)
N_BODY = 20

# pair columns
HX, HY, HZ, ETA0, N_ELEMS, ACTIVE = range(6)
N_PAIR = 6

# element columns
ER, EDR, ECHORD, EXMID = range(4)
N_ELEM = 4

# rigid-body state columns, state (N, N_STATE)
PX, PY, PZ, QW, QX, QY, QZ, VX, VY, VZ, WX, WY, WZ = range(13)
N_STATE = 13

# diagnostics columns, diag (N, N_DIAG): last substep's world acceleration, body angular
# acceleration, world aerodynamic force, body aerodynamic torque, and the same force and
# torque averaged over the control interval
AX, AY, AZ, DWX, DWY, DWZ, FX, FY, FZ, TX, TY, TZ, MFX, MFY, MFZ, MTX, MTY, MTZ = range(18)
N_DIAG = 18
