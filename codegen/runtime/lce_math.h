/*
 * lce_math.h - deterministic float32 math library of lce-ctrl.
 *
 * Every function is built from float + - * /, comparisons and selects
 * (c ? a : b) only: no libm, no <math.h>, no bit casts, no float<->integer
 * conversions, no data-dependent loops.  The cost of every call is fixed.
 * lce_ctrl/reference/fmath32.py performs exactly the same float operations in
 * the same order in numpy float32, so the two agree bit for bit on any IEEE
 * single-precision machine with round-to-nearest-even, no FMA contraction and
 * gradual underflow (gcc: -std=c99 -ffp-contract=off -fno-fast-math).
 * On the TMS320F28335 (FPU32) keep RND32 = round-to-nearest; note that the
 * FPU32 flushes denormal operands/results to zero, so agreement with the host
 * is only guaranteed for results and intermediates in the normal range.
 *
 * C99, 32-bit float only (no 64-bit floating point, no 64-bit integers), no heap, no recursion.
 * Cost per call (fixed): see OP_COSTS in lce_ctrl/reference/fmath32.py, e.g.
 * sqrt 84 ops, sin/cos 45 (both together: sincos 53), exp 72, tanh 69 (1 div), atan2 58 (1 div).
 *
 * Semantics (all functions return NaN for a NaN argument unless stated):
 *   lce_sqrtf   sqrt(+0)=+0, sqrt(-0)=-0 (IEEE), sqrt(x<0)=NaN,
 *               sqrt(+inf)=+inf, sqrt(-inf)=NaN.  Max error 1 ULP (measured 0.79),
 *               exact on perfect squares.
 *   lce_sinf    sin(+-0)=+-0, sin(+-inf)=NaN.  <= 4 ULP or 1e-7 absolute for
 *   lce_cosf    |x| <= 1e4 (3-part Cody-Waite pi/2 reduction); finite and
 *               |result| <= 1 for every finite x (measured: 1.9 ULP where
 *               |result| > 1e-3, 8.5e-8 absolute; 1e-6 absolute at 1e5; the
 *               result is meaningless, but bounded, beyond ~6e6).
 *   lce_tanhf   tanh(+-0)=+-0, tanh(+-inf)=+-1, exactly +-1 for |x| >= 9.011.
 *               Max error 2 ULP (measured 1.51).
 *   lce_expf    exp(-inf)=+0, exp(+inf)=+inf; overflows to +inf for
 *               x > 88.7228, underflows (gradually, through denormals) to +0
 *               for x < -103.97.  Max error 1.5 ULP (measured 1.01, denormal results
 *               counted in units of 2^-149).
 *   lce_atan2f  atan2(y, x) in [-pi, pi], C99 special cases:
 *               atan2(+-0, x<0 or -inf) = +-pi, atan2(+-0, x>0 or +inf) = +-0,
 *               atan2(y!=0, +-0) = +-pi/2, atan2(+-inf, finite) = +-pi/2,
 *               atan2(+-inf, +inf) = +-pi/4, atan2(+-inf, -inf) = +-3pi/4,
 *               atan2(+-y, -inf) = +-pi, atan2(+-y, +inf) = +-0 (y finite).
 *               Max error 3 ULP (measured 2.06).
 *               Deviation from C99: atan2(+-0, -0) returns +-0 (C99: +-pi),
 *               i.e. x = -0 is treated as +0 when y is also zero.
 *   lce_floorf  exact for all floats; floor(+-0)=+-0, |x| >= 2^23 and +-inf
 *               returned unchanged.
 *   lce_fabsf   |x|, fabs(-0)=+0; NaN in -> NaN out.
 *   lce_fminf   C99: if one operand is NaN the other is returned (NaN only if
 *   lce_fmaxf   both are NaN); for equal operands (incl. -0 vs +0) the
 *               second operand y is returned.
 *   lce_signf   -1 for x < 0, +1 for x > 0, x itself for +-0 (keeps the sign
 *               of zero) and for NaN (NaN in -> NaN out).
 */
#ifndef LCE_MATH_H
#define LCE_MATH_H

#ifdef __cplusplus
extern "C" {
#endif

float lce_sqrtf(float x);
float lce_sinf(float x);
float lce_cosf(float x);
float lce_sincosf(float x, float *cos_out); /* returns lce_sinf(x), *cos_out = lce_cosf(x) */
float lce_tanhf(float x);
float lce_atan2f(float y, float x);
float lce_expf(float x);
float lce_floorf(float x);
float lce_fabsf(float x);
float lce_fminf(float x, float y);
float lce_fmaxf(float x, float y);
float lce_signf(float x);

#ifdef __cplusplus
}
#endif

#endif /* LCE_MATH_H */
