/* gnc_sensor_processing.c, gnc_process_ss.cc, gnc_process_gyro.cc
   Transcribed from the thesis, Appendix A.2.2, A.2.5 and A.2.8 (Mark Van de Loo, 2013-2014).
   Edits for the testbed are marked TESTBED.
*/
#include <math.h>

#include "fswstate.h"

int gnc_sensor_processing(fswstate *fsw)
{
  //Magnetometer
  //B_magnetometer assumed to be updated by Nanomind black box for now.

  //Sun Sensors
  gnc_process_ss(fsw);

  //Gyros
  gnc_process_gyro(fsw);

  return(0);
}

int gnc_process_ss(fswstate *fsw)
{
  //convert from sensor output units to a cosine.
  //TESTBED: the listing divides by 400.0, the "typical" open circuit voltage of the photodiode in sunlight;
  //the lab LED's full-scale voltage is a parameter. TESTBED: channels the EM does not read are zero (5.1.3).
  double ss_meas[6];
  int panel;
  for(panel = 0; panel < fsw->num_panels; panel++){
    ss_meas[panel] = fsw->ss_channel_used[panel] ? (fsw->sunsensor_raw[panel]) / fsw->ss_full_scale : 0.0;
  }

  //Determine whether we can see the sun
  fsw->valid_sunvec_meas = 0;
  for(panel = 0; panel < fsw->num_panels; panel++){
    if(ss_meas[panel]>fsw->ss_thresh){
      fsw->valid_sunvec_meas = 1;
      break;
    }
  }

  //calculate sun vector from sun sensor cosine measurements:
  if(fsw->valid_sunvec_meas){
    //SBF-X component of Sun Vector
    if(ss_meas[3] > ss_meas[0]){
      fsw->sunvec_meas[0] = -ss_meas[3];
    }
    else{
      fsw->sunvec_meas[0] = ss_meas[0];
    }
    if(fabs(fsw->sunvec_meas[0]) < fsw->ss_thresh){
      fsw->sunvec_meas[0] = 0.0;
    }

    //SBF-Y component of Sun Vector
    if(ss_meas[4] > ss_meas[1]){
      fsw->sunvec_meas[1] = -ss_meas[4];
    }
    else{
      fsw->sunvec_meas[1] = ss_meas[1];
    }
    if(fabs(fsw->sunvec_meas[1]) < fsw->ss_thresh){
      fsw->sunvec_meas[1] = 0.0;
    }

    //SBF-Z component of Sun Vector
    if(ss_meas[5] > ss_meas[2]){
      fsw->sunvec_meas[2] = -ss_meas[5];
    }
    else{
      fsw->sunvec_meas[2] = ss_meas[2];
    }
    if(fabs(fsw->sunvec_meas[2]) < fsw->ss_thresh){
      fsw->sunvec_meas[2] = 0.0;
    }

    //normalize sunvec_meas
    double sm_mag = sqrt(pow(fsw->sunvec_meas[0],2) + pow(fsw->sunvec_meas[1],2) +
                         pow(fsw->sunvec_meas[2],2));
    if(sm_mag > fsw->ss_min_vector_norm){  //TESTBED: the listing's 0.3 as a parameter
      int i;
      for(i = 0; i < 3; i++){
        fsw->sunvec_meas[i] = fsw->sunvec_meas[i]/sm_mag;
      }
    }
    else{
      fsw->valid_sunvec_meas = 0;
      int i2;
      for(i2 = 0; i2 < 3; i2++){
        fsw->sunvec_meas[i2] = 0.0;
      }
    }
  }
  else{
    int i;
    for(i = 0; i < 3; i++){
      fsw->sunvec_meas[i] = 0.0;
    }
  }
  return(0);
}

int gnc_process_gyro(fswstate *fsw)
{
  //Gyros
  //TESTBED: the listing copies channels 0..2; the EM has no gyros 0 and 1 (5.1.2), so the channel and sign of
  //each SBF axis are parameters (0, 1, 2 and +1 reproduce the listing).
  int ind;
  for(ind = 0; ind < 3; ind++){
    fsw->body_rates_meas[ind] = fsw->gyro_axis_sign[ind] * fsw->gy_gyro_out[fsw->gyro_axis_channel[ind]];
  }
  return(0);
}
