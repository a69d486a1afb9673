/* usmf_random: a random generator equal, bit for bit, to CPython 3's `random.Random`.
 *
 * What is reproduced (CPython 3.11, Modules/_randommodule.c and Lib/random.py):
 * - random.Random(s) for a str (or bytes) seed, version 2: the seed becomes the integer
 *   int.from_bytes(s + sha512(s).digest(), "big"); its absolute value is cut into 32-bit words,
 *   least significant first, and MT19937's init_by_array runs over them;
 * - random(): a = genrand >> 5, b = genrand >> 6, (a * 67108864 + b) / 9007199254740992;
 * - uniform(a, b) = a + (b - a) random();
 * - gauss(mu, sigma): the Box-Muller pair of Lib/random.py, the second value cached in
 *   gauss_next for the next call.
 * SHA-512 (FIPS 180-4) and MT19937 (Matsumoto and Nishimura 1998) are written out here.
 *
 * The generator is plain old data (no pointers): an FMU state copies it with memcpy.
 * No dependencies beyond libm. C99.
 */
#ifndef USMF_RANDOM_H
#define USMF_RANDOM_H

#include <stddef.h>
#include <stdint.h>

#include "usmf_ns.h"   /* the external names are the model's: <MODEL>_usmf_sha512 */
#define usmf_sha512 USMF_NS(usmf_sha512)
#define usmf_pyrandom_seed_bytes USMF_NS(usmf_pyrandom_seed_bytes)
#define usmf_pyrandom_seed_str USMF_NS(usmf_pyrandom_seed_str)
#define usmf_pyrandom_seed_uint64 USMF_NS(usmf_pyrandom_seed_uint64)
#define usmf_pyrandom_genrand USMF_NS(usmf_pyrandom_genrand)
#define usmf_pyrandom_random USMF_NS(usmf_pyrandom_random)
#define usmf_pyrandom_uniform USMF_NS(usmf_pyrandom_uniform)
#define usmf_pyrandom_gauss USMF_NS(usmf_pyrandom_gauss)
#define usmf_pyrandom_check USMF_NS(usmf_pyrandom_check)

#define USMF_MT_N 624

typedef struct {
    uint32_t mt[USMF_MT_N];
    int index;            /* next word of mt to temper; USMF_MT_N: regenerate first */
    int has_gauss_next;   /* Lib/random.py's gauss_next is not None */
    double gauss_next;
} usmf_PyRandom;

/* SHA-512 of len bytes. */
void usmf_sha512(const unsigned char *data, size_t len, unsigned char digest[64]);

/* random.Random(bytes) / random.Random(str) (the str as its UTF-8 bytes), seed version 2; any length. */
void usmf_pyrandom_seed_bytes(usmf_PyRandom *r, const unsigned char *s, size_t len);
void usmf_pyrandom_seed_str(usmf_PyRandom *r, const char *s);

/* random.Random(n) for a non-negative integer n below 2^64 (init_by_array over its words). */
void usmf_pyrandom_seed_uint64(usmf_PyRandom *r, uint64_t n);

uint32_t usmf_pyrandom_genrand(usmf_PyRandom *r);          /* getrandbits(32) */
double usmf_pyrandom_random(usmf_PyRandom *r);             /* random() in [0, 1) */
double usmf_pyrandom_uniform(usmf_PyRandom *r, double a, double b);
double usmf_pyrandom_gauss(usmf_PyRandom *r, double mu, double sigma);

/* A generator from an FMU state, before it is used: index in 0..USMF_MT_N, a key (mt) that is not
   all zero (MT19937's one dead state), has_gauss_next 0 or 1 and a finite gauss_next.
   0 if valid, else 1 and the reason. */
int usmf_pyrandom_check(const usmf_PyRandom *r, char *msg, size_t n);

#endif
