/* custom_math.c
   Not listed in the thesis; written for the testbed. The choices it forces on the listed code:

   - mult_quat(p, q, out) is the Hamilton product p (x) q on scalar-last storage [q1 q2 q3 q4]:
       vec(out) = p4 vec(q) + q4 vec(p) + vec(p) x vec(q),   out4 = p4 q4 - vec(p) . vec(q).
     gnc_torque_cmd computes q_err = conj(att_quat_cmd) (x) att_quat. With the quaternion mapping ECI (the lab) to
     SBF, this Hamilton order makes q_err the rotation from the commanded to the estimated attitude in SBF axes,
     so -2 K_p q_err is a restoring torque and the thesis's 90 deg slew about +Z (Table 4.1, Fig. 4-20) commands a
     torque about +Z. The other order (Shuster's p (x) q = Hamilton q (x) p) would turn the error into ECI axes,
     which agrees only while the body turns about the commanded axis alone, and with the pseudocode's
     conj(q) (x) q_cmd (A.77) the law would be positive feedback.
   - quat_conj negates the vector part (the inverse of a unit quaternion).
   - inv_7x7 is Gauss-Jordan elimination with partial pivoting (no test for singularity: a singular Q + R gives
     inf/NaN, as a plain inverse on the EM would); inv_3x3 is the adjugate over the determinant.
   - Sums run in index order, products as written; the Python port (rig/em) agrees to rounding (tests).
*/
#include <math.h>

#include "custom_math.h"

void cross(const double a[3], const double b[3], double out[3])
{
  double c0 = a[1] * b[2] - a[2] * b[1];
  double c1 = a[2] * b[0] - a[0] * b[2];
  double c2 = a[0] * b[1] - a[1] * b[0];
  out[0] = c0;
  out[1] = c1;
  out[2] = c2;
}

void dot(const double a[3], const double b[3], double *out)
{
  *out = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

void vec_minus(const double a[3], const double b[3], double out[3])
{
  int i;
  for (i = 0; i < 3; i++) out[i] = a[i] - b[i];
}

void mult_3x3(double a[3][3], double b[3][3], double out[3][3])
{
  int i, j, k;
  for (i = 0; i < 3; i++) {
    for (j = 0; j < 3; j++) {
      double s = 0.0;
      for (k = 0; k < 3; k++) s += a[i][k] * b[k][j];
      out[i][j] = s;
    }
  }
}

void mult_3x3_3x1(double a[3][3], const double v[3], double out[3])
{
  int i;
  for (i = 0; i < 3; i++) out[i] = a[i][0] * v[0] + a[i][1] * v[1] + a[i][2] * v[2];
}

void inv_3x3(double a[3][3], double out[3][3])
{
  double c00 = a[1][1] * a[2][2] - a[1][2] * a[2][1];
  double c01 = a[1][2] * a[2][0] - a[1][0] * a[2][2];
  double c02 = a[1][0] * a[2][1] - a[1][1] * a[2][0];
  double det = a[0][0] * c00 + a[0][1] * c01 + a[0][2] * c02;
  out[0][0] = c00 / det;
  out[0][1] = (a[0][2] * a[2][1] - a[0][1] * a[2][2]) / det;
  out[0][2] = (a[0][1] * a[1][2] - a[0][2] * a[1][1]) / det;
  out[1][0] = c01 / det;
  out[1][1] = (a[0][0] * a[2][2] - a[0][2] * a[2][0]) / det;
  out[1][2] = (a[0][2] * a[1][0] - a[0][0] * a[1][2]) / det;
  out[2][0] = c02 / det;
  out[2][1] = (a[0][1] * a[2][0] - a[0][0] * a[2][1]) / det;
  out[2][2] = (a[0][0] * a[1][1] - a[0][1] * a[1][0]) / det;
}

void mult_7x7(double a[7][7], double b[7][7], double out[7][7])
{
  int i, j, k;
  for (i = 0; i < 7; i++) {
    for (j = 0; j < 7; j++) {
      double s = 0.0;
      for (k = 0; k < 7; k++) s += a[i][k] * b[k][j];
      out[i][j] = s;
    }
  }
}

void mult_7x7_7x1(double a[7][7], const double v[7], double out[7])
{
  int i, k;
  for (i = 0; i < 7; i++) {
    double s = 0.0;
    for (k = 0; k < 7; k++) s += a[i][k] * v[k];
    out[i] = s;
  }
}

void transp_7x7(double a[7][7], double out[7][7])
{
  int i, j;
  for (i = 0; i < 7; i++)
    for (j = 0; j < 7; j++) out[j][i] = a[i][j];
}

void inv_7x7(double a[7][7], double out[7][7])
{
  double m[7][14];
  int i, j, k;
  for (i = 0; i < 7; i++) {
    for (j = 0; j < 7; j++) {
      m[i][j] = a[i][j];
      m[i][j + 7] = (i == j) ? 1.0 : 0.0;
    }
  }
  for (k = 0; k < 7; k++) {
    int piv = k;
    for (i = k + 1; i < 7; i++)
      if (fabs(m[i][k]) > fabs(m[piv][k])) piv = i;
    if (piv != k) {
      for (j = 0; j < 14; j++) {
        double t = m[k][j];
        m[k][j] = m[piv][j];
        m[piv][j] = t;
      }
    }
    double p = m[k][k];
    for (j = 0; j < 14; j++) m[k][j] /= p;
    for (i = 0; i < 7; i++) {
      if (i == k) continue;
      double f = m[i][k];
      for (j = 0; j < 14; j++) m[i][j] -= f * m[k][j];
    }
  }
  for (i = 0; i < 7; i++)
    for (j = 0; j < 7; j++) out[i][j] = m[i][j + 7];
}

void quat_conj(const double q[4], double out[4])
{
  out[0] = -q[0];
  out[1] = -q[1];
  out[2] = -q[2];
  out[3] = q[3];
}

void mult_quat(const double p[4], const double q[4], double out[4])
{
  double pxq[3];
  cross(p, q, pxq);
  double o0 = p[3] * q[0] + q[3] * p[0] + pxq[0];
  double o1 = p[3] * q[1] + q[3] * p[1] + pxq[1];
  double o2 = p[3] * q[2] + q[3] * p[2] + pxq[2];
  double o3 = p[3] * q[3] - (p[0] * q[0] + p[1] * q[1] + p[2] * q[2]);
  out[0] = o0;
  out[1] = o1;
  out[2] = o2;
  out[3] = o3;
}
