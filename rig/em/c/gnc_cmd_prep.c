/* gnc_cmd_prep.c, gnc_thrust_alloc.cc
   Transcribed from the thesis, Appendix A.6.2 and A.6.5 (Mark Van de Loo, 2013). Edits marked TESTBED.
*/
#include <math.h>

#include "fswstate.h"
#include "custom_math.h"

static void thruster_torque(fswstate *fsw);
void project(double err_vec[3], fswstate *fsw, int *thruster, double *amount);

int gnc_cmd_prep(fswstate *fsw)
{
  //Run thrust allocation
  //TESTBED: with the control law off (command 4) the thrusters keep their ground-commanded levels.
  fsw->thr_fault = 0;
  if(fsw->control_enabled){
    gnc_thrust_alloc(fsw);
  }
  else{
    thruster_torque(fsw);
  }

  int j;
  for(j = 0;j<3;j++){
    fsw->M_tot[j] = fsw->torque_thr[j];
    //TODO: Update to include all torques, and update calculation of
    //torque_actual to be more accurate.
  }
  return(0);
}

int gnc_thrust_alloc(fswstate *fsw)
{
  double err[3];
  double torque_actual[3];
  double thr_trq_cmd[MAX_THR];

  int thrind;
  for(thrind = 0; thrind<fsw->num_thr; thrind++){
    thr_trq_cmd[thrind] = 0.0;
  }

  //make initial error equal to entire torque command
  int j;
  for(j=0;j<3;j++){
    err[j] = fsw->torque_cmd[j];
  }

  //calculate magnitude of error
  double norm_err;
  norm_err = sqrt(pow(err[0],2) + pow(err[1],2) + pow(err[2],2));

  int l;
  for(l=0;l<3;l++){
    torque_actual[l] = 0.0;
  }

  int iter = 0;
  int thruster;
  double amount;
  //loop until error is within tolerance or until max iter is reached
  while((norm_err > fsw->thr_alloc_tol) && (iter < fsw->thr_alloc_maxiter)){
    //project error along each of the available torque vectors, choose
    //thruster that produces the torque closest to the direction of
    //the error, scale according to projection
    project(err,fsw,&thruster,&amount);

    //Thr 99 event - no available control torque within 90 degrees of desired
    if(thruster > fsw->num_thr){
      fsw->n_thruster_99 += 1;  //TESTBED: counted (listing: printf "THRUSTER 99 EVENT")
      break;
    }

    //add prescribed thrust to the total thrust command vector
    thr_trq_cmd[thruster] = thr_trq_cmd[thruster] + amount;

    //update actual commanded torque and error
    int k;
    for(k=0;k<3;k++){
      torque_actual[k] = torque_actual[k] +
        amount*fsw->thr_torque_uvecs[thruster][k];
      err[k] = fsw->torque_cmd[k] - torque_actual[k];
    }

    //calculate magnitude of error
    norm_err = sqrt(pow(err[0],2) + pow(err[1],2) + pow(err[2],2));

    //update iteration counter
    iter = iter + 1;
  }

  if(norm_err < fsw->thr_alloc_tol){
    //scale thruster torque commands by maximum torque magnitude to produce a
    //percentage value for fsw->thr_cmd.
    int thr;
    double maxcmd;
    maxcmd = 1.0;
    for(thr = 0;thr<fsw->num_thr;thr++){
      fsw->thr_cmd[thr] = thr_trq_cmd[thr]/fsw->thr_torque_mag[thr];
      if(fsw->thr_cmd[thr] > maxcmd){
        maxcmd = fsw->thr_cmd[thr];
      }
    }

    if(maxcmd > (1.0 + fsw->eps)){
      int r;
      for(r=0;r<fsw->num_thr;r++){
        fsw->thr_cmd[r] = fsw->thr_cmd[r]/maxcmd;
      }
    }
  }
  else{
    int r;
    for(r=0;r<fsw->num_thr;r++){
      fsw->thr_cmd[r] = 0.0;
    }
    fsw->thr_fault = 1;  //TESTBED: flagged and counted (listing: printf "THRUST ALLOCATION FAULT")
    fsw->n_alloc_fault += 1;
  }

  //update estimated thruster torque for use in attitude determination
  thruster_torque(fsw);
  return(0);
}

static void thruster_torque(fswstate *fsw)
{
  //TESTBED: the listing's loop runs q <= num_thr, one past the thrusters (it reads zeros there unless
  //num_thr == MAX_THR, where it reads past the array); q < num_thr here.
  int q;
  int ind;
  for(ind = 0;ind<3;ind++){
    fsw->torque_thr[ind] = 0.0;
  }
  for(q = 0;q<fsw->num_thr;q++){
    for(ind = 0;ind<3;ind++){
      fsw->torque_thr[ind] = fsw->torque_thr[ind] + fsw->thr_cmd[q]*fsw->thr_torque_mag[q]*fsw->thr_torque_uvecs[q][ind];
    }
  }
}

void project(double err_vec[3], fswstate *fsw, int *thruster, double *amount)
{
  double proj;
  double proj_temp;
  int thr;

  proj = 0.0;
  thr = 99;

  int i;
  for(i=0;i<fsw->num_thr;i++){
    dot(err_vec,fsw->thr_torque_uvecs[i],&proj_temp);
    if(proj_temp > proj){
      proj = proj_temp;
      thr = i;
    }
  }

  *amount = proj;
  *thruster = thr;
}
