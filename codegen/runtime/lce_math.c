/*
 * lce_math.c - deterministic float32 math library of lce-ctrl (see lce_math.h).
 *
 * Rules kept here (they are what makes the numpy replay in
 * lce_ctrl/reference/fmath32.py bit-exact):
 *   - only float + - * /, unary minus, comparisons and selects (c ? a : b);
 *   - every constant is a C99 hex float literal with an f suffix (exact);
 *   - no loops, no branches on data, no integer conversions, no libm;
 *   - every expression is written in the evaluation order the Python mirror
 *     uses; do not "simplify" an expression here without changing fmath32.py.
 * Compile with -ffp-contract=off -fno-fast-math (no FMA contraction).
 */
#include "lce_math.h"

#define LCE_FLT_MAX 0x1.fffffep+127f
/* +inf and NaN built from constant arithmetic (no <math.h> INFINITY/NAN). */
static const float lce_inf_ = 0x1.fffffep+127f * 2.0f;
static const float lce_nan_ = (0x1.fffffep+127f * 2.0f) - (0x1.fffffep+127f * 2.0f);

/* Round-to-integer magic numbers. */
#define LCE_M23 0x1p+23f   /* 2^23: (x + 2^23) - 2^23 rounds 0 <= x < 2^23 */
#define LCE_M23H 0x1.8p+23f /* 1.5 * 2^23: rounds any |x| < 2^22 */

/* ------------------------------------------------------------------ fabs */
float lce_fabsf(float x)
{
    /* x <= 0 catches -0 (0 - (-0) = +0) and +0 (0 - 0 = +0). */
    return (x <= 0.0f) ? (0.0f - x) : x;
}

/* ------------------------------------------------------------ fmin/fmax */
float lce_fminf(float x, float y)
{
    float r = (x < y) ? x : y;   /* x NaN -> y */
    return (y >= y) ? r : x;     /* y NaN -> x */
}

float lce_fmaxf(float x, float y)
{
    float r = (x > y) ? x : y;   /* x NaN -> y */
    return (y >= y) ? r : x;     /* y NaN -> x */
}

/* ------------------------------------------------------------------ sign */
float lce_signf(float x)
{
    float r = (x < 0.0f) ? -1.0f : x;
    return (x > 0.0f) ? 1.0f : r;
}

/* ----------------------------------------------------------------- floor */
float lce_floorf(float x)
{
    float ax = lce_fabsf(x);
    float m = (x < 0.0f) ? -LCE_M23 : LCE_M23;
    float r = (x + m) - m;                 /* x rounded to nearest integer */
    r = (r > x) ? (r - 1.0f) : r;          /* correct round-up to floor */
    r = (ax > 0.0f) ? r : x;               /* keeps the sign of zero */
    return (ax < LCE_M23) ? r : x;         /* |x| >= 2^23, inf, NaN: x */
}

/* ------------------------------------------------------------------ sqrt */
float lce_sqrtf(float x)
{
    float m = x;
    float s = 1.0f;
    int dn, up;
    float y, hm, r, d;

    /* Scale m = x * 4^-e into [1/4, 1) and s = 2^e (all exact): seven levels, each scaling
     * down (m >= hi) or up (m < lo), never both; denormals need the 4^32 step up twice,
     * the last step down takes [1, 4) to [1/4, 1). One multiply per level
     * for m and one for s (a level's two steps used to take two each). */
    dn = m >= 0x1p+64f; up = m < 0x1p-64f;
    m = m * (dn ? 0x1p-64f : (up ? 0x1p+64f : 1.0f));
    s = s * (dn ? 0x1p+32f : (up ? 0x1p-32f : 1.0f));
    dn = m >= 0x1p+32f; up = m < 0x1p-64f;
    m = m * (dn ? 0x1p-32f : (up ? 0x1p+64f : 1.0f));
    s = s * (dn ? 0x1p+16f : (up ? 0x1p-32f : 1.0f));
    dn = m >= 0x1p+16f; up = m < 0x1p-32f;
    m = m * (dn ? 0x1p-16f : (up ? 0x1p+32f : 1.0f));
    s = s * (dn ? 0x1p+8f : (up ? 0x1p-16f : 1.0f));
    dn = m >= 0x1p+8f; up = m < 0x1p-16f;
    m = m * (dn ? 0x1p-8f : (up ? 0x1p+16f : 1.0f));
    s = s * (dn ? 0x1p+4f : (up ? 0x1p-8f : 1.0f));
    dn = m >= 0x1p+4f; up = m < 0x1p-8f;
    m = m * (dn ? 0x1p-4f : (up ? 0x1p+8f : 1.0f));
    s = s * (dn ? 0x1p+2f : (up ? 0x1p-4f : 1.0f));
    dn = m >= 0x1p+2f; up = m < 0x1p-4f;
    m = m * (dn ? 0x1p-2f : (up ? 0x1p+4f : 1.0f));
    s = s * (dn ? 0x1p+1f : (up ? 0x1p-2f : 1.0f));
    dn = m >= 0x1p+0f; up = m < 0x1p-2f;
    m = m * (dn ? 0x1p-2f : (up ? 0x1p+2f : 1.0f));
    s = s * (dn ? 0x1p+1f : (up ? 0x1p-1f : 1.0f));

    /* y ~ 1/sqrt(m): cubic minimax guess (0.7 %), two Newton steps. */
    y = -0x1.380f5p+1f;
    y = y * m + 0x1.8ea862p+2f;
    y = y * m + -0x1.7a43aep+2f;
    y = y * m + 0x1.8e5f64p+1f;
    hm = 0.5f * m;
    y = y * (1.5f - (hm * y) * y);
    y = y * (1.5f - (hm * y) * y);
    /* sqrt(m) = m * y, one correction step r += (y/2) (m - r^2). */
    r = m * y;
    d = m - r * r;
    r = r + (0.5f * y) * d;
    r = r * s;

    r = (x < lce_inf_) ? r : x;                    /* +inf -> +inf, NaN -> NaN */
    return (x > 0.0f) ? r : ((x < 0.0f) ? lce_nan_ : x); /* +-0 -> +-0 */
}

/* ------------------------------------------------------------ sin / cos */
/*
 * x = q*pi/2 + r, q = round(x * 2/pi), r by a 3-part Cody-Waite reduction
 * (P1, P2 have 8 and 11 significant bits, so q*P1 and q*P2 are exact for
 * |q| < 2^13, i.e. |x| < ~1.2e4).  r is clamped to [-1, 1] so that a garbage
 * reduction for huge |x| still gives a bounded result.  frac = (q/4) mod 1
 * in {0, .25, .5, .75} selects the quadrant.
 */
static void lce_sincos_core_(float x, float *sp, float *cp, float *fp)
{
    float t, q, r, z, w, ps, pc, u, fl;

    t = x * 0x1.45f306p-1f;                 /* 2/pi */
    q = (t + LCE_M23H) - LCE_M23H;
    r = x - q * 0x1.92p+0f;
    r = r - q * 0x1.fb4p-12f;
    r = r - q * 0x1.4442d2p-24f;
    r = (r > 1.0f) ? 1.0f : r;
    r = (r < -1.0f) ? -1.0f : r;

    z = r * r;
    /* sin r = r * (1 + z*(s1 + z*(s2 + z*s3))) - the product form keeps -0 */
    ps = -0x1.9ab792p-13f;
    ps = ps * z + 0x1.110c06p-7f;
    ps = ps * z + -0x1.555552p-3f;
    ps = r * (1.0f + z * ps);
    /* cos r = ((c0 + z*(c1 + z*c2)) * z^2 - z/2) + 1 */
    pc = 0x1.9bc63p-16f;
    pc = pc * z + -0x1.6c12aap-10f;
    pc = pc * z + 0x1.555554p-5f;
    w = z * z;
    pc = (pc * w - 0.5f * z) + 1.0f;

    u = q * 0.25f;
    fl = (u + LCE_M23H) - LCE_M23H;
    fl = (fl > u) ? (fl - 1.0f) : fl;
    *sp = ps;
    *cp = pc;
    *fp = u - fl;
}

float lce_sinf(float x)
{
    float s, c, f;
    lce_sincos_core_(x, &s, &c, &f);
    return (f < 0.125f) ? s : ((f < 0.375f) ? c : ((f < 0.625f) ? -s : -c));
}

float lce_cosf(float x)
{
    float s, c, f;
    lce_sincos_core_(x, &s, &c, &f);
    return (f < 0.125f) ? c : ((f < 0.375f) ? -s : ((f < 0.625f) ? -c : s));
}

/* sin and cos of one angle from one argument reduction (the chain's joint angles need both):
 * the bits of lce_sinf(x) (returned) and lce_cosf(x) (*cos_out), for about the cost of one. */
float lce_sincosf(float x, float *cos_out)
{
    float s, c, f;
    lce_sincos_core_(x, &s, &c, &f);
    *cos_out = (f < 0.125f) ? c : ((f < 0.375f) ? -s : ((f < 0.625f) ? -c : s));
    return (f < 0.125f) ? s : ((f < 0.375f) ? c : ((f < 0.625f) ? -s : -c));
}

/* ------------------------------------------------------------------- exp */
/*
 * Shared core: k = round(x / ln2) (integer-valued float, |x| < 2^21),
 * r = x - k*ln2 (2-part ln2, k*LN2_HI exact for |k| < 2^9), returns
 * exp(r) in [1/sqrt2, sqrt2] (degree-6 minimax) and k through *kp.
 */
static float lce_exp_core_(float x, float *kp)
{
    float t, k, r, z, p;

    t = x * 0x1.715476p+0f;                 /* log2(e) */
    k = (t + LCE_M23H) - LCE_M23H;
    r = x - k * 0x1.62e4p-1f;               /* ln2 hi */
    r = r - k * 0x1.7f7d1cp-20f;            /* ln2 lo */
    z = r * r;
    p = 0x1.6c6ap-10f;
    p = p * r + 0x1.120b9cp-7f;
    p = p * r + 0x1.5555bap-5f;
    p = p * r + 0x1.5554dcp-3f;
    p = p * r + 0x1p-1f;
    p = 1.0f + (r + z * p);
    *kp = k;
    return p;
}

/* One step of the 2^k ladder: if ka >= j then ka -= j and return 2^+-j. */
#define LCE_LADDER(j, fpos, fneg) \
    c = ka >= (j); ka = c ? ka - (j) : ka; f = c ? (neg ? (fneg) : (fpos)) : 1.0f

float lce_expf(float x)
{
    float xc, k, ka, p, f, fa, fb;
    int c, neg;

    /* exp(88.75) overflows, exp(-104) rounds to 0: clamping changes nothing
     * else and bounds k to [-150, 128]. NaN passes the clamps. */
    xc = (x > 0x1.63p+6f) ? 0x1.63p+6f : x;
    xc = (xc < -0x1.ap+6f) ? -0x1.ap+6f : xc;
    p = lce_exp_core_(xc, &k);

    /* p * 2^k: greedy decomposition of |k| over 64,64,32,...,1.  The small
     * factors are applied first (exact, the product stays normal), the two
     * 2^+-64 factors last, so a denormal result is rounded only once. */
    neg = k < 0.0f;
    ka = neg ? -k : k;
    LCE_LADDER(0x1p+6f, 0x1p+64f, 0x1p-64f); fa = f;
    LCE_LADDER(0x1p+6f, 0x1p+64f, 0x1p-64f); fb = f;
    LCE_LADDER(0x1p+5f, 0x1p+32f, 0x1p-32f); p = p * f;
    LCE_LADDER(0x1p+4f, 0x1p+16f, 0x1p-16f); p = p * f;
    LCE_LADDER(0x1p+3f, 0x1p+8f, 0x1p-8f);   p = p * f;
    LCE_LADDER(0x1p+2f, 0x1p+4f, 0x1p-4f);   p = p * f;
    LCE_LADDER(0x1p+1f, 0x1p+2f, 0x1p-2f);   p = p * f;
    c = ka >= 1.0f; f = c ? (neg ? 0x1p-1f : 0x1p+1f) : 1.0f; p = p * f;
    p = p * fa;
    return p * fb;
}

#undef LCE_LADDER

/* ------------------------------------------------------------------ tanh */
/*
 * |x| < 0.55: x * (1 + z*P(z)), z = x^2 (degree-11 odd minimax).
 * else: sign(x) * (1 - e) / (1 + e), e = exp(-2|x|) with |x| clamped to 10
 * (the quotient is exactly 1 for |x| >= 9.011).  exp(-v), 0 <= v <= 20, only
 * needs k in [-29, 0]: a 5-step negative ladder.
 */
float lce_tanhf(float x)
{
    float ax, z, q, ps, u, k, ka, e, f, t;
    int c;

    ax = lce_fabsf(x);
    z = x * x;
    q = -0x1.b24544p-8f;
    q = q * z + 0x1.5d505p-6f;
    q = q * z + -0x1.b9a582p-5f;
    q = q * z + 0x1.111006p-3f;
    q = q * z + -0x1.555554p-2f;
    ps = x * (1.0f + z * q);

    u = (ax > 10.0f) ? 10.0f : ax;
    e = lce_exp_core_(-2.0f * u, &k);
    ka = -k;
    c = ka >= 0x1p+4f; ka = c ? ka - 0x1p+4f : ka; f = c ? 0x1p-16f : 1.0f; e = e * f;
    c = ka >= 0x1p+3f; ka = c ? ka - 0x1p+3f : ka; f = c ? 0x1p-8f : 1.0f;  e = e * f;
    c = ka >= 0x1p+2f; ka = c ? ka - 0x1p+2f : ka; f = c ? 0x1p-4f : 1.0f;  e = e * f;
    c = ka >= 0x1p+1f; ka = c ? ka - 0x1p+1f : ka; f = c ? 0x1p-2f : 1.0f;  e = e * f;
    c = ka >= 1.0f;    f = c ? 0x1p-1f : 1.0f;  e = e * f;
    t = (1.0f - e) / (1.0f + e);
    t = (x < 0.0f) ? -t : t;
    return (ax < 0x1.19999ap-1f) ? ps : t;  /* 0.55 */
}

/* ----------------------------------------------------------------- atan2 */
/*
 * a = min(|x|,|y|) / max(|x|,|y|) folded to |z| <= tan(pi/8) with
 * atan(a) = pi/4 + atan((a-1)/(a+1)) (degree-11 odd minimax); one division.  When y = +-0 the
 * division computes 1/y = +-inf so that the sign of a zero y is seen.
 */
float lce_atan2f(float y, float x)
{
    float ax, ay, mx, mn, g, num, den, z, z2, q, a, r;
    int sw, bi, big, yz, xn, neg;

    ax = lce_fabsf(x);
    ay = lce_fabsf(y);
    sw = ay > ax;
    mx = sw ? ay : ax;
    mn = sw ? ax : ay;
    bi = mn > LCE_FLT_MAX;                  /* both infinite */
    mx = bi ? 1.0f : mx;
    mn = bi ? 1.0f : mn;
    g = (mx > 0x1p+126f) ? 0x1p-2f : 1.0f;  /* keep mn + mx finite */
    mx = mx * g;
    mn = mn * g;
    big = mn > 0x1.a8279ap-2f * mx;         /* tan(pi/8) */
    num = big ? mn - mx : mn;
    den = big ? mn + mx : mx;
    yz = ay > 0.0f;                         /* false for y = +-0 (and NaN) */
    num = yz ? num : 1.0f;
    den = yz ? den : y;
    z = num / den;

    z2 = z * z;
    q = -0x1.08e4fcp-4f;
    q = q * z2 + 0x1.b84faep-4f;
    q = q * z2 + -0x1.24245ep-3f;
    q = q * z2 + 0x1.999764p-3f;
    q = q * z2 + -0x1.555554p-2f;
    a = z + (z * z2) * q;

    /* pi/4, pi/2, pi as float + tail (-0x1.777a5cp-26/-25/-24). */
    r = big ? 0x1.921fb6p-1f + (a + -0x1.777a5cp-26f) : a;  /* pi/4 + atan(z) */
    r = sw ? 0x1.921fb6p+0f - (r - -0x1.777a5cp-25f) : r;   /* pi/2 - r */
    xn = x < 0.0f;
    r = xn ? 0x1.921fb6p+1f - (r - -0x1.777a5cp-24f) : r;   /* pi - r */
    r = yz ? r : (xn ? 0x1.921fb6p+1f : 0.0f);
    neg = yz ? (y < 0.0f) : (z < 0.0f);
    r = neg ? -r : r;
    a = ax + ay;                            /* NaN iff x or y is NaN */
    return (a <= a) ? r : a;
}
