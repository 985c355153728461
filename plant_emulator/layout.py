"""Index layout of the flat float64 arrays the kernel works on (state, discrete state, inputs, aux, params).

These are literal integers on purpose: Numba freezes them into the compiled code. If you change this file,
delete ``plant_emulator/__pycache__`` so the on-disk JIT cache is rebuilt.
"""

# --- continuous state x -------------------------------------------------------------------------------
X_WE = 0        #: engine speed omega_e [rad/s]
X_WC = 1        #: clutch disc speed omega_c [rad/s]
X_WM = 2        #: mainshaft speed omega_m [rad/s]
X_WW = 3        #: wheel speed omega_w [rad/s]
X_DCM = 4       #: clutch-damper twist dtheta_cm [rad] (eq. 5)
X_DMW = 5       #: half-shaft twist dtheta_mw [rad] (eq. 6)
X_XC = 6        #: throwout bearing / piston position x_c [m], increasing = opening
X_VC = 7        #: piston velocity [m/s]
X_PA = 8        #: chamber pressure p_A (gauge) [Pa] (eq. 18)
X_YV = 9        #: spool position y_v [m] (eq. 16)
X_VV = 10       #: spool velocity [m/s]
X_TE = 11       #: engine torque lag state [N*m]
X_E_ENG = 12    #: int Te*omega_e dt [J]
X_E_CL = 13     #: int Tc*omega_sl dt [J] (eq. 22 integrand, whole run)
X_E_LOAD = 14   #: int T_L*omega_w dt [J] (road load)
X_E_LOSS = 15   #: int T_loss*omega_w dt [J] (driveline efficiency loss)
X_E_DAMP = 16   #: int of the viscous damper/shaft losses [J]
X_E_SYNC = 17   #: int T_s*omega_m dt [J] (work taken from the mainshaft by the synchronizer)
X_E_JUMP = 18   #: stored energy removed by discrete events (lock-up merge, gear in/out) [J]
NX = 19

# --- discrete state z (int64) -------------------------------------------------------------------------
Z_LOCKED = 0    #: 1 = clutch stuck (engaged model, eq. 7)
Z_GEAR = 1      #: engaged gear, 0 = out of gear
Z_TARGET = 2    #: gear requested while out of gear (0 = neutral)
Z_SLIPDIR = 3   #: sign of the slip speed used for the kinetic friction torque (+1/-1)
Z_SYNCDIR = 4   #: sign of omega_m - omega_target used for the synchronizer friction (+1/-1)
Z_RUNNING = 5   #: 1 = engine running, 0 = stalled (stays stopped)
Z_STOP_LO = 6   #: piston in contact with the closed-side end stop
Z_STOP_HI = 7   #: piston in contact with the open-side end stop
Z_BLOCKED = 8   #: a gear-out request is being refused (torque through the clutch too high)
NZ = 9

# --- inputs u -----------------------------------------------------------------------------------------
U_I = 0         #: solenoid current [A]
U_TE = 1        #: engine torque request [N*m]
U_TS = 2        #: synchronizer torque magnitude [N*m]
U_GEAR = 3      #: gear request (0 = neutral)
NU = 4

# --- auxiliary (algebraic) outputs --------------------------------------------------------------------
A_TE = 0        #: actual engine torque [N*m]
A_TEMAX = 1     #: full-load torque at omega_e [N*m]
A_TEMIN = 2     #: closed-throttle torque at omega_e [N*m]
A_TC = 3        #: transmitted clutch torque [N*m]
A_TCHAR = 4     #: characteristic (kinetic) torque T_c(x_c) [N*m]
A_TCAP = 5      #: static capacity [N*m]
A_TNEED = 6     #: torque the clutch must carry to keep omega_e = omega_c [N*m]
A_TS = 7        #: signed synchronizer torque on the mainshaft [N*m]
A_TL = 8        #: road load at the wheels [N*m]
A_TLOSS = 9     #: driveline loss torque at the wheels [N*m]
A_TSH = 10      #: half-shaft torque at the wheels [N*m]
A_TDC = 11      #: damper torque (spring + viscous) [N*m]
A_SLIPACC = 12  #: d(omega_e - omega_c)/dt [rad/s^2]
A_VACC = 13     #: vehicle acceleration [m/s^2]
A_FSPR = 14     #: diaphragm/release spring load at the bearing [N]
A_Q = 15        #: valve flow into chamber A [m^3/s]
A_FSTOP = 16    #: end-stop force on the piston [N]
A_WTGT = 17     #: synchronizer target speed omega_w*i_g*i_d of the requested gear [rad/s]
NA = 18

# --- event kinds (kernel codes) -----------------------------------------------------------------------
EV_LOCKUP = 1
EV_BREAKAWAY = 2
EV_GEAR_OUT = 3
EV_GEAR_IN = 4
EV_STALL = 5
EV_END_STOP = 6
EV_GEAR_OUT_BLOCKED = 7
EV_SLIP_REVERSAL = 8
EV_COLS = 5      #: event row: [t, kind, a, b, c]
EV_MAX = 32      #: events buffer rows per cycle

# --- one float64 buffer "mem" holds x, u, aux, the work rows, the event rows and the x_c history ------
M_X = 0
M_U = NX
M_AUX = M_U + NU
M_W = M_AUX + NA                 #: 6 work rows of NX
M_EV = M_W + 6 * NX              #: EV_MAX rows of EV_COLS
M_XCH = M_EV + EV_MAX * EV_COLS  #: bearing positions over one cycle (XCH_LEN)
XCH_LEN = 4097
NMEM = M_XCH + XCH_LEN

# --- packed parameters p ------------------------------------------------------------------------------
# engine
P_JE = 0
P_TAU_E = 1
P_W_IDLE = 2
P_W_STALL = 3
P_GOV_ON = 4
P_GOV_KP = 5
P_GOV_TMAX = 6
P_W_EPS_E = 7        #: speed band of the stopped engine's friction [rad/s]
P_FL_N = 8
P_FL_W = 9           # 12 slots
P_FL_T = 21          # 12 slots
P_DR_N = 33
P_DR_W = 34          # 8 slots
P_DR_T = 42          # 8 slots
# driveline
P_JC = 50
P_JM = 51
P_JS1 = 52
P_JS2 = 53
P_JT = 54
P_ID = 55
P_IG = 56            # 5 slots, gears 1..5
P_K1 = 61            #: damper pre-stage stiffness [N*m/rad]
P_K2 = 62            #: damper main stage [N*m/rad]
P_K3 = 63            #: damper stop stage [N*m/rad]
P_DA = 64            #: pre-stage half width [rad]
P_DB = 65            #: main-stage limit (stop) [rad]
P_BCM = 66
P_KTW = 67
P_BTW = 68
P_ETA = 69
P_TS_MAX = 70
P_SYNC_TOL = 71
P_GEAROUT_TMAX = 72
P_WHEEL_HELD = 73
P_LOCK_BAND = 74
P_T_STICK = 75
P_MU_RATIO = 76
# vehicle
P_JW = 77
P_RW = 78
P_MASS = 79
P_GRAV = 80
P_F0 = 81
P_GRADE = 82
P_RHO_A = 83
P_CDA = 84
P_W_EPS_W = 85
# clutch (one wear curve, chosen at pack time)
P_XKISS = 86
P_XFULL = 87
P_TMAX = 88
P_F_RES = 89         #: release load left at x_full [N]
P_REL_GAIN = 90      #: 1/(2 mu R_eff i_lever) [N per N*m]
P_XREST = 91
P_KPRE = 92
P_DEG_N = 93
P_DEG_DX = 94        # 8 slots
P_DEG_R = 102        # 8 slots
# actuator
P_PL = 110
P_PT = 111
P_RHO = 112
P_EL = 113
P_ALPHA = 114
P_NPOLY = 115
P_PATM = 116
P_PHI = 117
P_CVEL = 118
P_CLEAR = 119
P_WPORT = 120
P_UNDERLAP = 121
P_CLK = 122
P_DPTR = 123
P_MV = 124
P_KV = 125
P_FKO = 126
P_BV = 127
P_KI = 128
P_IMAX = 129
P_YMAX = 130
P_AP = 131
P_VT = 132
P_MP = 133
P_BP = 134
P_XMAX = 135
P_KSTOP = 136
P_CSTOP = 137
P_CQ = 138           #: phi*w*sqrt(2/rho), derived at pack time
P_PATM_N = 139       #: p_atm^(1/n), derived at pack time
P_ITOT = 140         #: i_g*i_d per gear 1..5 (5 slots), derived
P_JEQ = 145          #: J_eq per gear 1..5 (5 slots), derived
P_ROLL = 150         #: m g f0 cos(grade) [N], derived
P_GRADEF = 151       #: m g sin(grade) [N], derived
NP = 152
