/* gnc_attitude_kf.cc
   Unscented Kalman filter for the attitude quaternion and body rates.
   Transcribed from the thesis, Appendix A.3.8 (Mark Van de Loo, November 2013). Edits marked TESTBED.
   Where the extracted listing is garbled: d()'s "if (i = 4)" is read as "==" (as written, every rate derivative
   would be w_dot[0]); the Wc[14] line, cut off after "+ fsw->beta_kf", is closed with ");".
*/
#include <math.h>

#include "fswstate.h"
#include "custom_math.h"

double d(double state[], int i, fswstate *fsw);
int propagate(double state0[7], fswstate *fsw, double state4[7]);
void modified_chol(double Q[7][7], int n, double k, double alpha, double beta, double x_til[7][7]);

int gnc_attitude_kf(fswstate *fsw)
{
  //form sigma points
  int n = 7;
  int num_sig_pts = 2*n+1;

  double x_hat[7] = {0.0};
  int stind = 0;
  for(stind = 0;stind<n;stind++){
    x_hat[stind] = 0.0;
  }
  x_hat[0] = fsw->att_quat[0];
  x_hat[1] = fsw->att_quat[1];
  x_hat[2] = fsw->att_quat[2];
  x_hat[3] = fsw->att_quat[3];
  x_hat[4] = fsw->body_rates[0];
  x_hat[5] = fsw->body_rates[1];
  x_hat[6] = fsw->body_rates[2];

  double x_til[7][7] = {{0.0}};
  double sig_pts[7][15] = {{0.0}};

  int i = 0;
  for(stind = 0;stind<n;stind++){
    for(i = 0;i<num_sig_pts;i++){
      sig_pts[stind][i] = 0.0;
    }
  }

  int initind1 = 0;
  int initind2 = 0;
  for(initind1=0;initind1<7;initind1++){
    for(initind2=0;initind2<7;initind2++){
      x_til[initind1][initind2] = 0.0;
    }
  }

  modified_chol(fsw->Q_kf,n,fsw->k_kf,fsw->alpha_kf,fsw->beta_kf,x_til);

  for(stind = 0;stind<n;stind++){
    for(i = 0;i<n;i++){
      sig_pts[stind][i] = x_hat[stind] + x_til[stind][i];
      sig_pts[stind][i+n] = x_hat[stind] - x_til[stind][i];
    }
    sig_pts[stind][14] = x_hat[stind];
  }

  //normalize and properize quaternion parts of each sigma pt
  double quat_mag = 0.0;
  int quatind = 0;
  for(i=0;i<num_sig_pts;i++){
    quat_mag = sqrt(pow(sig_pts[0][i],2)+pow(sig_pts[1][i],2)
                    +pow(sig_pts[2][i],2)+pow(sig_pts[3][i],2));
    for(quatind = 0;quatind<4;quatind++){
      sig_pts[quatind][i] = sig_pts[quatind][i]/quat_mag;
    }
    if(sig_pts[3][i]<0.0){
      for(quatind = 0;quatind<4;quatind++){
        sig_pts[quatind][i] = -1.0*sig_pts[quatind][i];
      }
    }
  }

  //propagate each sigma point
  double x_hat_bef[7] = {0.0};
  double x_hat_aft[7] = {0.0};
  for(i=0;i<num_sig_pts;i++){
    for(stind = 0;stind<n;stind++){
      x_hat_bef[stind] = sig_pts[stind][i];
    }
    propagate(x_hat_bef,fsw,x_hat_aft);
    for(stind = 0;stind<n;stind++){
      sig_pts[stind][i] = x_hat_aft[stind];
    }
  }

  //normalize and properize quaternion parts of each sigma pt
  for(i=0;i<num_sig_pts;i++){
    quat_mag = sqrt(pow(sig_pts[0][i],2)+pow(sig_pts[1][i],2)
                    +pow(sig_pts[2][i],2)+pow(sig_pts[3][i],2));
    for(quatind = 0;quatind<4;quatind++){
      sig_pts[quatind][i] = sig_pts[quatind][i]/quat_mag;
    }
    if(sig_pts[3][i]<0.0){
      for(quatind = 0;quatind<4;quatind++){
        sig_pts[quatind][i] = -1.0*sig_pts[quatind][i];
      }
    }
  }

  //approximate estimate and covariance pre-measurement
  double x_hat_pre[7] = {0.0};
  double x_hat_post[7] = {0.0};
  double Q_pre[7][7] = {{0.0}};
  double Ws[15] = {0.0};
  double Wc[15] = {0.0};
  double lamb = 0.0;

  lamb = (fsw->alpha_kf*fsw->alpha_kf*((double)n + fsw->k_kf) - (double)n);

  for(i = 0;i<num_sig_pts;i++){
    Ws[i] = 1.0/(2.0*((double)n+lamb));
    Wc[i] = 1.0/(2.0*((double)n+lamb));
    Ws[14] = lamb/((double)n+lamb);
    Wc[14] = lamb/((double)n+lamb) + (1.0-fsw->alpha_kf*fsw->alpha_kf + fsw->beta_kf);
  }

  for(stind = 0;stind<n;stind++){
    x_hat_pre[stind] = 0.0;
    for(i = 0;i<num_sig_pts;i++){
      x_hat_pre[stind] = x_hat_pre[stind] + Ws[i]*sig_pts[stind][i];
    }
  }
  int qrow = 0;
  int qcol = 0;
  double xdif[7] = {0.0};
  for(qrow = 0;qrow<n;qrow++){
    for(qcol = 0;qcol<n;qcol++){
      Q_pre[qrow][qcol] = 0.0;
      for(i = 0;i<num_sig_pts;i++){
        for(stind = 0;stind<n;stind++){
          xdif[stind] = sig_pts[stind][i] - x_hat_pre[stind];
        }
        Q_pre[qrow][qcol] = Q_pre[qrow][qcol] + Wc[i]*(xdif[qrow]*xdif[qcol]);
      }
      Q_pre[qrow][qcol] = (Q_pre[qrow][qcol]) + fsw->W_kf[qrow][qcol];
    }
  }

  //measurement update
  if(fsw->valid_sunvec_meas){
    //y = [quat_meas body_rates_meas]'
    double y[7] = {0.0};
    for(stind = 0;stind<4;stind++){
      y[stind] = fsw->att_quat_meas[stind];
    }
    for(stind = 4;stind<7;stind++){
      y[stind] = fsw->body_rates_meas[stind-4];
    }

    //L = Q * (Q + R)^-1
    double Q_plus_R[7][7] = {{0.0}};
    for(qrow = 0;qrow<n;qrow++){
      for(qcol = 0;qcol<n;qcol++){
        Q_plus_R[qrow][qcol] = Q_pre[qrow][qcol] + fsw->R_kf[qrow][qcol];
      }
    }

    double Q_plus_R_inv[7][7] = {{0.0}};
    inv_7x7(Q_plus_R,Q_plus_R_inv);

    double L[7][7] = {{0.0}};
    mult_7x7(Q_pre,Q_plus_R_inv,L);

    //x_hat_post = x_hat_pre + L*(y - x_hat_pre)
    double res[7] = {0.0};
    for(stind = 0;stind<n;stind++){
      res[stind] = y[stind] - x_hat_pre[stind];
    }

    double Lres[7] = {0.0};
    mult_7x7_7x1(L,res,Lres);

    for(stind = 0;stind<n;stind++){
      x_hat_post[stind] = x_hat_pre[stind] + Lres[stind];
    }

    //Q_post = (I-L)*Q_pre*(I-L)' + L*R*L'
    double I_minus_L[7][7] = {{0.0}};
    for(qrow = 0;qrow<n;qrow++){
      for(qcol = 0;qcol<n;qcol++){
        if(qrow == qcol){
          I_minus_L[qrow][qcol] = 1.0 - L[qrow][qcol];
        }
        else{
          I_minus_L[qrow][qcol] = 0.0 - L[qrow][qcol];
        }
      }
    }

    double I_minus_L_T[7][7] = {{0.0}};
    transp_7x7(I_minus_L,I_minus_L_T);

    double term1_first[7][7] = {{0.0}};
    mult_7x7(I_minus_L,Q_pre,term1_first);

    double term1_all[7][7] = {{0.0}};
    mult_7x7(term1_first,I_minus_L_T,term1_all);

    double L_T[7][7] = {{0.0}};
    transp_7x7(L,L_T);

    double term2_first[7][7] = {{0.0}};
    mult_7x7(L,fsw->R_kf,term2_first);

    double term2_all[7][7] = {{0.0}};
    mult_7x7(term2_first,L_T,term2_all);

    for(qrow = 0;qrow<n;qrow++){
      for(qcol = 0;qcol<n;qcol++){
        fsw->Q_kf[qrow][qcol] = term1_all[qrow][qcol] + term2_all[qrow][qcol];
      }
    }
  }
  else{ // simply propagate if we can't see the sun
    for(stind = 0;stind<n;stind++){
      x_hat_post[stind] = x_hat_pre[stind];
    }
    for(qrow = 0;qrow<n;qrow++){
      for(qcol = 0;qcol<n;qcol++){
        fsw->Q_kf[qrow][qcol] = Q_pre[qrow][qcol];
      }
    }
  }

  //Transfer x_hat back to fsw variables
  for(quatind = 0;quatind<4;quatind++){
    fsw->att_quat[quatind] = x_hat_post[quatind];
  }
  //Normalize and properize
  double att_quat_mag = 0.0;
  att_quat_mag = sqrt(pow(fsw->att_quat[0],2)+pow(fsw->att_quat[1],2)
                      +pow(fsw->att_quat[2],2)+pow(fsw->att_quat[3],2));
  for(quatind = 0;quatind<4;quatind++){
    fsw->att_quat[quatind] = fsw->att_quat[quatind]/att_quat_mag;
  }
  if(fsw->att_quat[3] < 0.0){
    for(quatind = 0;quatind<4;quatind++){
      fsw->att_quat[quatind] = -1*fsw->att_quat[quatind];
    }
  }

  int wind = 0;
  for(wind = 0;wind<3;wind++){
    fsw->body_rates[wind] = x_hat_post[wind+4];
  }
  return(0);
}

int propagate(double state0[7], fswstate *fsw, double state4[7])
{
  double dt = fsw->cyc_period;
  int N = 7;

  double state1[7] = { 0.0 };
  double state2[7] = { 0.0 };
  double state3[7] = { 0.0 };
  double k1[7] = { 0.0 };
  double k2[7] = { 0.0 };
  double k3[7] = { 0.0 };
  double k4[7] = { 0.0 };  /* for Runge-Kutta */
  int i = 0;

  for (i=0; i<N; i++) state1[i] = state0[i]+0.5*(k1[i]=dt*d(state0, i, fsw));
  for (i=0; i<N; i++) state2[i] = state0[i]+0.5*(k2[i]=dt*d(state1, i, fsw));
  for (i=0; i<N; i++) state3[i] = state0[i]+    (k3[i]=dt*d(state2, i, fsw));
  for (i=0; i<N; i++) k4[i] =                           dt*d(state3, i, fsw);
  for (i=0; i<N; i++) state4[i] = state0[i]+(k1[i]+2*k2[i]+2*k3[i]+k4[i])/6.0;

  //normalize and properize quaternion
  double mag = 0.0;
  mag = sqrt(state4[0]*state4[0] + state4[1]*state4[1] + state4[2]*state4[2] +
             state4[3]*state4[3]);

  int quatind = 0;
  for(quatind = 0;quatind<4;quatind++){
    state4[quatind] = state4[quatind]/mag;
  }
  if(state4[3]<0.0){
    for(quatind = 0;quatind<4;quatind++){
      state4[quatind] = -1*state4[quatind];
    }
  }
  return(0);
}

double d(double state[], int i, fswstate *fsw)
{
  //Quaternion time derivative from Wertz
  if (i == 0) return(0.5*((state[1]*state[6]) - (state[2]*state[5]) + (state[3]*state[4])));
  if (i == 1) return(0.5*((-state[0]*state[6])+(state[2]*state[4])+(state[3]*state[5])));
  if (i == 2) return(0.5*((state[0]*state[5])-(state[1]*state[4])+(state[3]*state[6])));
  if (i == 3) return(0.5*((-state[0]*state[4])-(state[1]*state[5])-(state[2]*state[6])));

  if (i==4||i==5||i==6){
    //Angular rates time derivative from physics: w_dot = I^-1*(M_Tot - body_rates X H)
    double body_rates[3] = {0.0};
    int wind = 0;
    for(wind = 0;wind<3;wind++){
      body_rates[wind] = state[wind+4];
    }

    double H[3] = {0.0};
    mult_3x3_3x1(fsw->I,body_rates,H);

    double I_inv[3][3] = {{0.0}};
    inv_3x3(fsw->I,I_inv);

    double w_X_H[3] = {0.0};
    cross(body_rates,H,w_X_H);

    double M_minus_w_X_H[3] = {0.0};
    vec_minus(fsw->M_tot,w_X_H,M_minus_w_X_H);

    double w_dot[3] = {0.0};
    mult_3x3_3x1(I_inv,M_minus_w_X_H,w_dot);

    if (i == 4) return(w_dot[0]);
    if (i == 5) return(w_dot[1]);
    if (i == 6) return(w_dot[2]);
  }
  return(9999); //ERROR
}

void modified_chol(double Q[7][7], int n, double k, double alpha, double beta, double x_til[7][7])
{
  (void)beta;  // unused in the listing too
  int row2 = 0;
  int col2 = 0;
  for(row2 = 0;row2<n;row2++){
    for(col2 = 0;col2<n;col2++){
      x_til[row2][col2] = 0.0;
    }
  }

  x_til[0][0] = sqrt(Q[0][0]);

  int row1 = 0;
  for(row1 = 1;row1<n;row1++){
    x_til[row1][0] = (1/x_til[0][0])*Q[row1][0];
  }

  int col = 0;
  for(col = 1;col<n;col++){
    double sum1 = 0.0;
    sum1 = 0.0;
    int kk = 0;  // the listing names it k, shadowing the parameter k (unused in this loop)
    for(kk = 0;kk<col;kk++){
      sum1 = sum1 + (x_til[col][kk]*x_til[col][kk]);
    }
    x_til[col][col] = sqrt(Q[col][col] - sum1);
    int row = 0;
    for(row = col+1;row<n;row++){
      double sum2 = 0.0;
      sum2 = 0.0;
      int k1 = 0;
      for(k1 = 0;k1<col;k1++){
        sum2 = sum2 + x_til[row][k1]*x_til[col][k1];
      }
      x_til[row][col] = (1/(x_til[col][col]))*(Q[row][col] - sum2);
    }
  }

  int nind1 = 0;
  int nind2 = 0;
  double lamb = 0.0;
  lamb = alpha*alpha*((double)n + k) - (double)n;
  for(nind1 = 0;nind1<n;nind1++){
    for(nind2 = 0;nind2<n;nind2++){
      x_til[nind1][nind2] = sqrt((double) n + lamb)*x_til[nind1][nind2];
    }
  }
}
