"""Index layout of the flat arrays the kernel works on: continuous state x, discrete state z, inputs u,
algebraic outputs aux, event rows, and the one ``mem`` buffer that holds them. The parameter array's
indices are generated from the parameter declaration, in :mod:`plant_emulator.param_array`.

Plain module ints: Numba freezes them into the compiled code (and :mod:`plant_emulator.jit` keys its cache
on the package's sources, so an edit here recompiles).
"""

# --- continuous state x -------------------------------------------------------------------------------
X_WE = 0  #: engine speed omega_e [rad/s]
X_WC = 1  #: clutch disc speed omega_c [rad/s]
X_WM = 2  #: mainshaft speed omega_m [rad/s]
X_WW = 3  #: wheel speed omega_w [rad/s]
X_DCM = 4  #: clutch-damper twist dtheta_cm [rad] (eq. 5)
X_DMW = 5  #: half-shaft twist dtheta_mw [rad] (eq. 6)
X_XC = 6  #: throwout bearing / piston position x_c [m], increasing = opening
X_VC = 7  #: piston velocity [m/s]
X_PA = 8  #: chamber pressure p_A (gauge) [Pa] (eq. 18)
X_YV = 9  #: spool position y_v [m] (eq. 16)
X_VV = 10  #: spool velocity [m/s]
X_TE = 11  #: engine torque lag state [N*m]
X_E_ENG = 12  #: int Te*omega_e dt [J]
X_E_CL = 13  #: int Tc*omega_sl dt [J] (eq. 22 integrand, whole run)
X_E_LOAD = 14  #: int T_L*omega_w dt [J] (road load)
X_E_LOSS = 15  #: int T_loss*omega_w dt [J] (driveline efficiency loss)
X_E_DAMP = 16  #: int of the viscous damper/shaft losses [J]
X_E_SYNC = 17  #: int T_s*omega_m dt [J] (work taken from the mainshaft by the synchronizer)
X_E_JUMP = 18  #: stored energy removed by discrete events (lock-up merge, gear in/out) [J]
X_E_BRAKE = 19  #: int T_b*omega_w dt [J] (friction brake dissipation, >= 0)
NX = X_E_BRAKE + 1

# --- discrete state z (int64) -------------------------------------------------------------------------
Z_LOCKED = 0  #: 1 = clutch stuck (engaged model, eq. 7)
Z_GEAR = 1  #: engaged gear, 0 = out of gear
Z_TARGET = 2  #: gear requested while out of gear (0 = neutral)
Z_SLIPDIR = 3  #: sign of the slip speed used for the kinetic friction torque (+1/-1)
Z_SYNCDIR = 4  #: sign of omega_m - omega_target used for the synchronizer friction (+1/-1)
Z_RUNNING = 5  #: 1 = engine running, 0 = stalled (stays stopped)
Z_STOP_LO = 6  #: piston in contact with the closed-side end stop
Z_STOP_HI = 7  #: piston in contact with the open-side end stop
Z_BLOCKED = 8  #: a gear-out request is being refused (torque through the clutch too high)
Z_BRAKE_HELD = 9  #: 1 = the friction brake holds the wheel at rest (static friction, omega_w = 0)
Z_BRAKEDIR = 10  #: sign of the wheel speed the kinetic brake torque opposes while sliding (+1/-1)
NZ = Z_BRAKEDIR + 1

# --- inputs u -----------------------------------------------------------------------------------------
U_I = 0  #: solenoid current [A]
U_TE = 1  #: engine torque request [N*m]
U_TS = 2  #: synchronizer torque magnitude [N*m]
U_GEAR = 3  #: gear request (0 = neutral)
U_BRAKE = 4  #: driver's brake pedal [0..1] (brake torque capacity = pedal * brake_max_torque_nm)
NU = U_BRAKE + 1

# --- auxiliary (algebraic) outputs --------------------------------------------------------------------
A_TE = 0  #: actual engine torque [N*m]
A_TEMAX = 1  #: full-load torque at omega_e [N*m]
A_TEMIN = 2  #: closed-throttle torque at omega_e [N*m]
A_TC = 3  #: transmitted clutch torque [N*m]
A_TCHAR = 4  #: characteristic (kinetic) torque T_c(x_c) [N*m]
A_TCAP = 5  #: static capacity [N*m]
A_TNEED = 6  #: torque the clutch must carry to keep omega_e = omega_c [N*m]
A_TS = 7  #: signed synchronizer torque on the mainshaft [N*m]
A_TL = 8  #: road load at the wheels [N*m]
A_TLOSS = 9  #: driveline loss torque at the wheels [N*m]
A_TSH = 10  #: half-shaft torque at the wheels [N*m]
A_TDC = 11  #: damper torque (spring + viscous) [N*m]
A_SLIPACC = 12  #: d(omega_e - omega_c)/dt [rad/s^2]
A_VACC = 13  #: vehicle acceleration [m/s^2]
A_FSPR = 14  #: diaphragm/release spring load at the bearing [N]
A_Q = 15  #: valve flow into chamber A [m^3/s]
A_FSTOP = 16  #: end-stop force on the piston [N]
A_WTGT = 17  #: synchronizer target speed omega_w*i_g*i_d of the requested gear [rad/s]
A_TB = 18  #: friction brake torque on the wheels [N*m], positive against forward motion
NA = A_TB + 1

# --- event kinds (kernel codes) -----------------------------------------------------------------------
EV_LOCKUP = 1
EV_BREAKAWAY = 2
EV_GEAR_OUT = 3
EV_GEAR_IN = 4
EV_STALL = 5
EV_END_STOP = 6
EV_GEAR_OUT_BLOCKED = 7
EV_SLIP_REVERSAL = 8
EV_BRAKE_HOLD = 9  #: the brake sticks: the wheel is held at rest
EV_BRAKE_SLIP = 10  #: the brake slides: the torque it must hold exceeds its capacity (or the pedal is released)
EV_COLS = 5  #: event row: [t, kind, a, b, c]
EV_MAX = 32  #: events buffer rows per cycle

# --- one float64 buffer "mem" holds x, u, aux, the work rows, the event rows and the x_c history ------
M_X = 0
M_U = NX
M_AUX = M_U + NU
M_W = M_AUX + NA  #: 6 work rows of NX
M_EV = M_W + 6 * NX  #: EV_MAX rows of EV_COLS
M_XCH = M_EV + EV_MAX * EV_COLS  #: bearing positions over one cycle (XCH_LEN)
XCH_LEN = 4097
NMEM = M_XCH + XCH_LEN
