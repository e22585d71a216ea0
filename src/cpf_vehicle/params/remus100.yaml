# REMUS 100 after T. Prestero, "Verification of a six-degree of freedom simulation model for
# the REMUS autonomous underwater vehicle", MS thesis, MIT/WHOI, 2001 (tables of ch. 4 and his
# appendix of coefficients). SNAME notation and signs as in the source (X_udot < 0, X_uu < 0).
#
# Frame change: Prestero's body origin is the centre of buoyancy with the CG z_g = 1.96e-2 m
# below it; this model (paper eq. (23)) has its origin at the CG. The rigid inertias are moved
# to the CG with the parallel-axis theorem (below); the hydrodynamic coefficients are kept as
# published (moving added mass 2 cm also creates off-diagonal terms this model cannot hold).
#
# Dropped (not in the structure (23), which has diagonal M, J and diagonal damping):
#   added-mass couplings Y_rdot = 1.93, Z_qdot = -1.93, M_wdot = -1.93, N_vdot = 1.93;
#   added-mass cross terms X_wq, X_qq, X_vr, X_rr, Y_ur, Y_wp, Y_pq, Z_uq, Z_vp, Z_rp, M_uq,
#   M_vp, M_rp, N_ur, N_wp, N_pq (here the Coriolis terms -S(omega) M v and -S(v) M v of the
#   diagonal M reproduce the main ones: X_wq = Z_wdot, X_vr = -Y_vdot, Munk moment M_uw ~
#   -(Z_wdot - X_udot) u w);
#   crossflow cross terms Y_rr, Z_qq, M_ww, N_vv; body and fin lift Y_uv, Z_uw, M_uw, N_uv
#   (fin parts), fin forces Y_uudr, Z_uuds, M_uuds, N_uudr; propeller thrust and torque
#   (replaced by the pure surge force tau_u and the pure torques tau_q, tau_r of (23)).
name: remus100
kind: coefficients
description: REMUS 100, Prestero (2001) coefficients, diagonal part
environment:
  rho: 1030.0        # kg/m^3, Prestero's sea-water density (1.03e3)
  g: 9.81            # m/s^2
rigid_body:
  mass: 30.48        # kg, m = W / g = 299 / 9.81 (Prestero: W = 2.99e2 N)
  weight: 299.0      # N, Prestero W = 2.99e2
  buoyancy: 306.0    # N, Prestero B = 3.06e2 (7 N positively buoyant, as trimmed for safety)
  cb_above_cg: 0.0196  # m, Prestero z_g = 1.96e-2 (CG below the CB, x_g = y_g = 0)
  # Prestero (about the CB): I_xx = 1.77e-1, I_yy = 3.45, I_zz = 3.45 kg m^2. About the CG:
  # I_xx - m z_g^2 = 0.177 - 30.48 * 0.0196^2 = 0.1653; I_yy - m z_g^2 = 3.4383; I_zz (offset
  # along z) unchanged.
  inertia: [0.1653, 3.4383, 3.45]
added_mass:
  X_udot: -0.930     # kg, Prestero -9.30e-1
  Y_vdot: -35.5      # kg, Prestero -3.55e1
  Z_wdot: -35.5      # kg, Prestero -3.55e1
  K_pdot: -0.0704    # kg m^2/rad, Prestero -7.04e-2 (UNSURE: some re-implementations carry
                     # -1.41e-2; we could not check the thesis table itself)
  M_qdot: -4.88      # kg m^2/rad, Prestero -4.88
  N_rdot: -4.88      # kg m^2/rad, Prestero -4.88
quadratic_damping:
  X_uu: -1.62        # kg/m, Prestero axial drag -1.62
  # Prestero's table prints Y_vv = -1.31e3 and Z_ww = -1.31e2 for an axisymmetric hull; his
  # crossflow formula -1/2 rho c_dc int 2R dx (c_dc = 1.1, D = 0.191 m, L = 1.33 m) gives
  # ~ -1.3e2 for both, so -1.31e3 reads as a typo. UNSURE; we use -1.31e2 for both.
  Y_vv: -131.0       # kg/m (see above)
  Z_ww: -131.0       # kg/m, Prestero -1.31e2
  K_pp: -0.130       # kg m^2/rad^2, Prestero rolling resistance -1.30e-1 (UNSURE: one
                     # re-implementation carries -1.30e-3)
  # Published as M_qq = -1.88e2, N_rr = -9.40e1 (asymmetric for an axisymmetric hull; the hull
  # crossflow integral gives ~ -10). Kept as published (UNSURE; more damping is harmless here).
  M_qq: -188.0       # kg m^2/rad^2, Prestero -1.88e2
  N_rr: -94.0        # kg m^2/rad^2, Prestero -9.40e1
linear_damping:
  # Not in Prestero (his model is quadratic plus lift terms linear in v at speed u). Our small
  # linear terms: equal to the quadratic ones at 0.1 m/s (surge/sway/heave) and 0.1 rad/s
  # (pitch/yaw); roll: damping ratio 0.2 about the restoring moment,
  # K_p = -2 * 0.2 * sqrt(B z_B J_xx) = -0.4 * sqrt(306 * 0.0196 * (0.1653 + 0.0704)) = -0.476.
  X_u: -0.162        # kg/s, 0.1 * X_uu
  Y_v: -13.1         # kg/s, 0.1 * Y_vv
  Z_w: -13.1         # kg/s, 0.1 * Z_ww
  K_p: -0.476        # kg m^2/s (see above)
  M_q: -18.8         # kg m^2/s, 0.1 * M_qq
  N_r: -9.4          # kg m^2/s, 0.1 * N_rr
limits:
  # Plausible for REMUS 100 (our choice). Thrust: the axial drag at the 2.6 m/s (5 kn) top
  # speed is 1.62 * 2.6^2 = 11 N; 20 N leaves margin for acceleration. Torques: the fin moment
  # M_uuds u^2 delta_max = 6.15 kg/rad * (2 m/s)^2 * 0.237 rad (13.6 deg) = 5.8 N m at 2 m/s;
  # (23) has pure torques, which we cap at 10 N m (about fin authority at 2.6 m/s).
  surge_force: 20.0     # N
  pitch_torque: 10.0    # N m
  yaw_torque: 10.0      # N m
