/* custom_math.h
   The vector, matrix and quaternion helpers the thesis's listings call but do not list (custom_math.c).
   Arguments follow the listings' calls: inputs first, the result last.
*/
#ifndef CUSTOM_MATH_H
#define CUSTOM_MATH_H

void cross(const double a[3], const double b[3], double out[3]);
void dot(const double a[3], const double b[3], double *out);
void vec_minus(const double a[3], const double b[3], double out[3]);
void mult_3x3(double a[3][3], double b[3][3], double out[3][3]);
void mult_3x3_3x1(double a[3][3], const double v[3], double out[3]);
void inv_3x3(double a[3][3], double out[3][3]);
void mult_7x7(double a[7][7], double b[7][7], double out[7][7]);
void mult_7x7_7x1(double a[7][7], const double v[7], double out[7]);
void transp_7x7(double a[7][7], double out[7][7]);
void inv_7x7(double a[7][7], double out[7][7]);
void quat_conj(const double q[4], double out[4]);
void mult_quat(const double p[4], const double q[4], double out[4]);

#endif
