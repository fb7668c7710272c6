/* gnc_attitude_cl.c, gnc_torque_cmd.cc
   Transcribed from the thesis, Appendix A.5.2 and A.5.5 (Mark Van de Loo, September 2013). Edits marked TESTBED.
*/
#include <math.h>

#include "fswstate.h"
#include "custom_math.h"

int gnc_attitude_cl(fswstate *fsw)
{
  /* if(fsw->valid_sunvec_meas){ */
  //Run control law to find torque command
  gnc_torque_cmd(fsw);
  /* } */
  return(0);
}

int gnc_torque_cmd(fswstate *fsw)
{
  //Calculate angular rate error
  double w_err[3];
  int ind;
  for(ind = 0;ind<3;ind++){
    w_err[ind] = fsw->body_rates[ind] - fsw->body_rates_cmd[ind];
  }

  //Calculate quaternion error
  double q_err[4];
  double att_quat_cmd_conj[4];

  //att_quat_conj = fsw->att_quat*
  quat_conj(fsw->att_quat_cmd,att_quat_cmd_conj);

  //q_err = att_quat_cmd_conj (*) fsw->att_quat
  mult_quat(att_quat_cmd_conj,fsw->att_quat,q_err);

  //Normalize and properize q_err
  double q_err_mag;
  q_err_mag = sqrt(pow(q_err[0],2)+pow(q_err[1],2)
                   +pow(q_err[2],2)+pow(q_err[3],2));

  int quatind;
  for(quatind = 0;quatind<4;quatind++){
    q_err[quatind] = q_err[quatind]/q_err_mag;
  }

  if(q_err[3] < 0.0){
    for(quatind = 0;quatind<4;quatind++){
      q_err[quatind] = -1*q_err[quatind];
    }
  }

  //Calculate gyroscopic coupling term
  double gycouple[3];
  double H[3]; //spacecraft angular momentum

  //H = J*w
  mult_3x3_3x1(fsw->I,fsw->body_rates,H);

  //gycouple = cross(w,H)
  cross(fsw->body_rates,H,gycouple);

  //calculate integrand
  int intind;
  for(intind = 0;intind<3;intind++){
    fsw->integ_term[intind] = fsw->integ_term[intind] + 2*q_err[intind]*fsw->cyc_period;
    if(fsw->integ_term[intind] > fsw->integ_limit){  //TESTBED: the listing's 100 as a parameter
      fsw->integ_term[intind] = fsw->integ_limit;
    }
  }

  //Assemble control law, calculate torque command
  fsw->torque_cmd[0] = gycouple[0] - (fsw->K_p*2*q_err[0]) -
    (fsw->K_i*fsw->integ_term[0]) - (fsw->K_d*w_err[0]);
  fsw->torque_cmd[1] = gycouple[1] - (fsw->K_p*2*q_err[1]) -
    (fsw->K_i*fsw->integ_term[1]) - (fsw->K_d*w_err[1]);
  fsw->torque_cmd[2] = gycouple[2] - (fsw->K_p*2*q_err[2]) -
    (fsw->K_i*fsw->integ_term[2]) - (fsw->K_d*w_err[2]);

  return(0);
}
