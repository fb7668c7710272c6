/* gnc_attitude_determination.cc, gnc_TRIAD.cc
   Transcribed from the thesis, Appendix A.3.2 and A.3.5 (Mark Van de Loo, 2013). Edits marked TESTBED.
*/
#include <math.h>

#include "fswstate.h"
#include "custom_math.h"

int gnc_attitude_determination(fswstate *fsw)
{
  //use sensor data to compute attitude measurement
  if(fsw->valid_sunvec_meas){
    gnc_TRIAD(fsw);
  }
  else{
    int quatind;
    for(quatind = 0; quatind < 3; quatind++){
      fsw->att_quat_meas[quatind] = 0.0;
    }
    fsw->att_quat_meas[3] = 1.0;
  }

  if(fsw->use_attitude_kf){
    //use KF to estimate attitude quaternion and rates
    gnc_attitude_kf(fsw);
  }
  else{
    int quatind1;
    for(quatind1 = 0; quatind1 < 4; quatind1++){
      fsw->att_quat[quatind1] = fsw->att_quat_meas[quatind1];
    }
    int wind;
    for(wind = 0; wind < 3; wind++){
      fsw->body_rates[wind] = fsw->body_rates_meas[wind];
    }
  }
  return(0);
}

int gnc_TRIAD(fswstate *fsw)
{
  //TESTBED: listing lines 20-199 compute B_actual from the IGRF model and sunvec_actual from the Sun ephemeris.
  //On the rig both are lab-frame constants (the field fed along +Z, 5.2.1; the lamp), set in fsw->B_actual and
  //fsw->sunvec_actual by the testbed; the algorithm below is the listing from line 157 on.

  //Unit vector for Measured magnetic field
  double B_meas_mag;
  double B_meas[3];
  B_meas_mag = sqrt(pow(fsw->B_magnetometer[0],2) + pow(fsw->B_magnetometer[1],2)
                    +pow(fsw->B_magnetometer[2],2));
  B_meas[0] = fsw->B_magnetometer[0]/B_meas_mag;
  B_meas[1] = fsw->B_magnetometer[1]/B_meas_mag;
  B_meas[2] = fsw->B_magnetometer[2]/B_meas_mag;

  //V are "actual" vectors, W are measured vectors
  double r1[3];
  double r2[3];
  double r3[3];
  double s1[3];
  double s2[3];
  double s3[3];

  //r1 = V_actual_1
  int i;
  for(i=0;i<3;i++){
    r1[i] = fsw->B_actual[i];
  }

  //r2 = cross(V_actual_1,V_actual_2)/magnitude(cross(V_actual_1,V_actual_2))
  cross(fsw->B_actual,fsw->sunvec_actual,r2);
  double r2_mag;
  r2_mag = sqrt(pow(r2[0],2) + pow(r2[1],2) + pow(r2[2],2));
  int j;
  for(j=0;j<3;j++){
    r2[j] = r2[j]/r2_mag;
  }

  //r3 = cross(r1,r2)
  cross(r1,r2,r3);

  //s1 = W_meas_1
  int indk;
  for(indk=0;indk<3;indk++){
    s1[indk] = B_meas[indk];
  }

  //s2 = cross(W_meas_1,W_meas_2)/magnitude(cross(W_meas_1,W_meas_2))
  cross(B_meas,fsw->sunvec_meas,s2);
  double s2_mag;
  s2_mag = sqrt(pow(s2[0],2) + pow(s2[1],2) + pow(s2[2],2));
  int l;
  for(l=0;l<3;l++){
    s2[l] = s2[l]/s2_mag;
  }

  //s3 = cross(s1,s2)
  cross(s1,s2,s3);

  //ECI to SBF Transformation Matrix
  double A[3][3];
  double A_1[3][3];
  double A_2[3][3];

  int row;
  int col;
  for(row = 0;row<3;row++){
    A_1[row][0] = s1[row];
    A_1[row][1] = s2[row];
    A_1[row][2] = s3[row];
  }

  for(col=0;col<3;col++){
    A_2[0][col] = r1[col];
    A_2[1][col] = r2[col];
    A_2[2][col] = r3[col];
  }

  mult_3x3(A_1,A_2,A);

  //From Wertz p 415:
  fsw->att_quat_meas[3] = 0.5*pow((1+A[0][0]+A[1][1]+A[2][2]),0.5);
  fsw->att_quat_meas[0] = 1.0/(4.0*fsw->att_quat_meas[3])*(A[1][2] - A[2][1]);
  fsw->att_quat_meas[1] = 1.0/(4.0*fsw->att_quat_meas[3])*(A[2][0] - A[0][2]);
  fsw->att_quat_meas[2] = 1.0/(4.0*fsw->att_quat_meas[3])*(A[0][1] - A[1][0]);

  //Normalize and properize
  double att_quat_meas_mag;
  att_quat_meas_mag = sqrt(pow(fsw->att_quat_meas[0],2)+pow(fsw->att_quat_meas[1],2)
                           +pow(fsw->att_quat_meas[2],2)+pow(fsw->att_quat_meas[3],2));

  int quatind;
  for(quatind = 0;quatind<4;quatind++){
    fsw->att_quat_meas[quatind] = fsw->att_quat_meas[quatind]/att_quat_meas_mag;
  }

  if(fsw->att_quat_meas[3] < 0.0){
    for(quatind = 0;quatind<4;quatind++){
      fsw->att_quat_meas[quatind] = -1*fsw->att_quat_meas[quatind];
    }
  }
  return(0);
}
