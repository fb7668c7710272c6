/* fswstate.h
   The FSW state variable data structure of the TSat ADCS flight software, after the thesis's initialize_fsw.h
   (Appendix A.8): the same names, units and meanings. What the testbed FSW does not use (IGRF coefficients,
   ECI position, the Julian-date epoch of the field model) is kept out; what the rig adds is marked TESTBED.
   The testbed (rig/em/flight_c.py) reads the layout of this struct from the compiled library
   (fswstate_layout.c), so a lab header may order the fields differently or add its own, as long as these
   names exist with these types.
*/
#ifndef FSWSTATE_H
#define FSWSTATE_H

#ifdef __cplusplus
extern "C" {
#endif

#define MAX_GND_CMD 1000
#define MAX_THR 8

typedef struct {
  double eps;        /* fsw epsilon (for double comparisons etc.) */
  int time_cntr;     /* fsw integer time counter, incremented once each fsw cycle */
  double time;       /* fsw time (sec) */
  double jd;         /* current Julian date (days) */
  double jd0;        /* initial Julian date (days) */
  double PI;         /* 3.14159265359 */

  double thr_cmd[MAX_THR]; /* commanded thrust level of each thruster, 0.0 = off to 1.0 = full throttle */
  int num_thr;             /* number of thrusters onboard */
  double cyc_period;       /* length of the ACS fsw cycle (sec) */

  int max_gnd_cmd;                       /* number of ground commands in the table */
  double ground_cmd_time[MAX_GND_CMD];   /* time to execute ground command (sec) */
  int ground_cmd_num[MAX_GND_CMD];       /* command number */
  int ground_cmd_intarg[MAX_GND_CMD];    /* integer argument */
  double ground_cmd_dubarg1[MAX_GND_CMD];
  double ground_cmd_dubarg2[MAX_GND_CMD];
  double ground_cmd_dubarg3[MAX_GND_CMD];
  double ground_cmd_dubarg4[MAX_GND_CMD];
  int ground_cmd_executed[MAX_GND_CMD];  /* 1 = already executed */

  double B_magnetometer[3]; /* field as measured by the magnetometer, SBF */
  double B_actual[3];       /* unit vector of the field in ECI (the lab frame on the rig) */
  double sunsensor_raw[6];  /* [solar panel] output of each sun sensor (mV) */
  double gy_gyro_out[6];    /* gyro "gyro_out" register (rad/sec) */
  double body_rates[3];     /* body rates as estimated (rad/sec) */
  double body_rates_cmd[3]; /* commanded body rates (rad/sec) */
  double att_quat[4];       /* ECI-to-SBF attitude quaternion, scalar last */
  double att_quat_cmd[4];   /* commanded ECI-to-SBF quaternion */
  int num_panels;           /* number of solar panels */
  double ss_thresh;         /* cosine above which a sun sensor sees the sun */
  double sunvec_meas[3];    /* unit Sun vector in SBF from the sun sensors */
  double sunvec_actual[3];  /* unit Sun vector in ECI (the lab frame on the rig) */
  int valid_sunvec_meas;    /* 1 = valid sun sensor measurement this cycle */

  double I[3][3];           /* spacecraft inertia matrix (kg m^2) */
  double K_p;               /* proportional gain */
  double K_i;               /* integral gain */
  double K_d;               /* derivative gain */
  double integ_term[3];     /* integral term in the control law */
  double torque_cmd[3];     /* torque commanded by the attitude controller (N m) */

  double thr_alloc_tol;             /* tolerance on the thrust allocation error (N m) */
  int thr_alloc_maxiter;            /* maximum thrust allocation iterations */
  double thr_torque_uvecs[MAX_THR][3]; /* unit torque direction of each thruster */
  double thr_torque_mag[MAX_THR];   /* torque of each thruster at full throttle (N m) */
  double torque_thr[3];             /* predicted torque of the thrusters (N m) */
  double M_tot[3];                  /* total actuator moment (N m) */

  double Q_kf[7][7];        /* Kalman filter estimate covariance */
  double W_kf[7][7];        /* process noise covariance */
  double R_kf[7][7];        /* sensor noise covariance */
  double body_rates_meas[3]; /* body rates measured by the gyros (rad/sec) */
  double att_quat_meas[4];  /* ECI-to-SBF quaternion measured by gnc_TRIAD */
  int use_attitude_kf;      /* 1 = use the KF, 0 = take the measurements as truth */
  double k_kf;
  double alpha_kf;
  double beta_kf;

  /* TESTBED: constants the listing hard-codes, as parameters (the lab LED is not the Sun) */
  double ss_full_scale;     /* listing: 400.0 mV, the Sun's open-circuit voltage; the lab LED gives 42 (2.1.2) */
  double ss_min_vector_norm; /* listing: 0.3 */
  double integ_limit;       /* listing: 100 */
  /* TESTBED: the EM's sensor wiring (5.1.2, 5.1.3) */
  int ss_channel_used[6];   /* 1 = the FSW reads this sun sensor channel, 0 = it reads zero */
  int gyro_axis_channel[3]; /* gyro channel measuring each SBF axis (listing: 0, 1, 2) */
  double gyro_axis_sign[3]; /* and its sign (listing: +1) */
  /* TESTBED: ground commands 4 CONTROL and 5 ESTIMATOR */
  int control_enabled;      /* 1 = control law and thrust allocation run, 0 = thrusters hold commanded levels */
  /* TESTBED: the listing's printf events, counted */
  int thr_fault;            /* 1 = this cycle's thrust allocation faulted */
  int n_thruster_99;        /* THRUSTER 99 EVENT */
  int n_alloc_fault;        /* THRUST ALLOCATION FAULT */
} fswstate;

int tsat_gnc(fswstate *fsw);
int gnc_sensor_processing(fswstate *fsw);
int gnc_process_ss(fswstate *fsw);
int gnc_process_gyro(fswstate *fsw);
int gnc_attitude_determination(fswstate *fsw);
int gnc_TRIAD(fswstate *fsw);
int gnc_attitude_kf(fswstate *fsw);
int gnc_guidance(fswstate *fsw);
int fsw_gnd_cmd(fswstate *fsw);
int gnc_attitude_cl(fswstate *fsw);
int gnc_torque_cmd(fswstate *fsw);
int gnc_cmd_prep(fswstate *fsw);
int gnc_thrust_alloc(fswstate *fsw);

#ifdef __cplusplus
}
#endif
#endif
