/* tsat_gnc.cc
   Main functionality of the TSat ADCS flight software: the five tasks of one cycle.
   Transcribed from the thesis, Appendix A.1.2 (Mark Van de Loo, Spring 2013). Edits marked TESTBED.
*/
#include "fswstate.h"

int tsat_gnc(fswstate *fsw)
{
  //read sensor data
  gnc_sensor_processing(fsw);

  //run attitude determination
  gnc_attitude_determination(fsw);

  //run guidance
  gnc_guidance(fsw);

  //run attitude control law
  //TESTBED: only with the control law on (command 4); off, the torque command is zero.
  if(fsw->control_enabled){
    gnc_attitude_cl(fsw);
  }
  else{
    int i;
    for(i = 0;i<3;i++) fsw->torque_cmd[i] = 0.0;
  }

  //run command preparation
  gnc_cmd_prep(fsw);

  fsw->time_cntr +=1;
  fsw->time = fsw->time_cntr*fsw->cyc_period;
  fsw->jd = fsw->jd0 + fsw->time_cntr*fsw->cyc_period/86400.0;

  return(0);
}
