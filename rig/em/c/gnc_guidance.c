/* gnc_guidance.cc, fsw_gnd_cmd.c
   Transcribed from the thesis, Appendix A.4.2 and A.4.5 (Mark Van de Loo, 2013). Edits marked TESTBED.
*/
#include "fswstate.h"

int gnc_guidance(fswstate *fsw)
{
  //execute ground commands
  fsw_gnd_cmd(fsw);
  return(0);
}

int fsw_gnd_cmd(fswstate *fsw)
{
  //TESTBED: the listing's printf of each executed command is left to the testbed's telemetry.
  int index;
  for(index = 0;index<fsw->max_gnd_cmd;index++){
    if(fsw->time+fsw->eps>=fsw->ground_cmd_time[index] &&
       fsw->ground_cmd_executed[index]==0){

      //Command #1: THRUSTLEVEL[thrusternumber][thrustlevel]
      if(fsw->ground_cmd_num[index] == 1){
        fsw->thr_cmd[fsw->ground_cmd_intarg[index]] = fsw->ground_cmd_dubarg1[index];
        fsw->ground_cmd_executed[index] = 1;
      }

      //Command #2: ATT_QUAT[q0][q1][q2][q3(scalar)]
      if(fsw->ground_cmd_num[index] == 2){
        fsw->att_quat_cmd[0] = fsw->ground_cmd_dubarg1[index];
        fsw->att_quat_cmd[1] = fsw->ground_cmd_dubarg2[index];
        fsw->att_quat_cmd[2] = fsw->ground_cmd_dubarg3[index];
        fsw->att_quat_cmd[3] = fsw->ground_cmd_dubarg4[index];
        fsw->ground_cmd_executed[index] = 1;
      }

      //TESTBED: Command #3: BODY_RATES[wx][wy][wz] (rad/s; Table 4.1 commands body rates)
      if(fsw->ground_cmd_num[index] == 3){
        fsw->body_rates_cmd[0] = fsw->ground_cmd_dubarg1[index];
        fsw->body_rates_cmd[1] = fsw->ground_cmd_dubarg2[index];
        fsw->body_rates_cmd[2] = fsw->ground_cmd_dubarg3[index];
        fsw->ground_cmd_executed[index] = 1;
      }

      //TESTBED: Command #4: CONTROL[1 = control law, 0 = hold ground-commanded thrust levels]
      if(fsw->ground_cmd_num[index] == 4){
        fsw->control_enabled = fsw->ground_cmd_intarg[index];
        fsw->ground_cmd_executed[index] = 1;
      }

      //TESTBED: Command #5: ESTIMATOR[use_attitude_kf]
      if(fsw->ground_cmd_num[index] == 5){
        fsw->use_attitude_kf = fsw->ground_cmd_intarg[index];
        fsw->ground_cmd_executed[index] = 1;
      }
    }
  }
  return(0);
}
