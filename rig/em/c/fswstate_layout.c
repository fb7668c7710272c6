/* fswstate_layout.c
   Testbed glue, not flight code: tells the testbed (rig/em/flight_c.py) where each fswstate field it reads or
   writes lives, so the compiled flight code's own header decides the layout. Compiled with the flight sources'
   include directory first: a lab header lacking one of these names fails to build, naming it.
*/
#include <stddef.h>

#include "fswstate.h"

typedef struct {
  const char *name;
  size_t offset;
  size_t size;
} fsw_field;

#define F(x) { #x, offsetof(fswstate, x), sizeof(((fswstate *)0)->x) }

static const fsw_field fields[] = {
  F(eps), F(time_cntr), F(time), F(jd), F(jd0), F(PI), F(thr_cmd), F(num_thr), F(cyc_period),
  F(max_gnd_cmd), F(ground_cmd_time), F(ground_cmd_num), F(ground_cmd_intarg), F(ground_cmd_dubarg1),
  F(ground_cmd_dubarg2), F(ground_cmd_dubarg3), F(ground_cmd_dubarg4), F(ground_cmd_executed),
  F(B_magnetometer), F(B_actual), F(sunsensor_raw), F(gy_gyro_out), F(body_rates), F(body_rates_cmd),
  F(att_quat), F(att_quat_cmd), F(num_panels), F(ss_thresh), F(sunvec_meas), F(sunvec_actual),
  F(valid_sunvec_meas), F(I), F(K_p), F(K_i), F(K_d), F(integ_term), F(torque_cmd), F(thr_alloc_tol),
  F(thr_alloc_maxiter), F(thr_torque_uvecs), F(thr_torque_mag), F(torque_thr), F(M_tot), F(Q_kf), F(W_kf),
  F(R_kf), F(body_rates_meas), F(att_quat_meas), F(use_attitude_kf), F(k_kf), F(alpha_kf), F(beta_kf),
  F(ss_full_scale), F(ss_min_vector_norm), F(integ_limit), F(ss_channel_used), F(gyro_axis_channel),
  F(gyro_axis_sign), F(control_enabled), F(thr_fault), F(n_thruster_99), F(n_alloc_fault),
  { NULL, 0, 0 }
};

const fsw_field *fswstate_fields(void) { return fields; }
size_t fswstate_size(void) { return sizeof(fswstate); }
