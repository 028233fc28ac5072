// S^0 of the cuda back-end: the pair matrix of level 0, bit-packed (element j of row i is bit
// j & 63 of word j >> 6), both halves, in the caller's element order.
//
// Compiled at run time by PyCUDA (SourceModule, no_extern_c=True) with -fmad=false and
// -DICR_K=<extreme points per element> -DICR_D=<dimension>; without them it compiles for triangles
// in 3D (the PTX test of tests/test_icr_cuda.py builds every variant).
//
// EXACTNESS. fc_elements must decide every pair exactly as icrcage.icr._kernels.fc_elements
// (numba) does, to the last bit: borderline pairs are common (a 3e-8 change of the sphere's
// vertices flips 72 of its 22 million pairs). Hence
//   * the same expression, in the same order of operations: per extreme-point pair (u, v),
//     s_a = 0, s_b = 0, l2 = 0; for c = 0 .. D-1:
//       dy = pb[c] - pa[c]; dx = pa[c] - pb[c]; s_a += dy * na[c]; s_b += dx * nb[c]; l2 += dy * dy
//     and the pair passes iff s_a*s_a > cos2*l2 && s_b*s_b > cos2*l2 && s_a*s_b > 0;
//   * no fused multiply-add anywhere: nvcc contracts a*b + c into one FMA by default (-fmad=true),
//     which rounds once instead of twice. The products and sums below are written with the
//     round-to-nearest intrinsics __dmul_rn / __dadd_rn / __dsub_rn, which nvcc never contracts,
//     AND the module is built with -fmad=false (belt and braces). The PTX test checks that no
//     fma instruction is emitted.
// The predicate is symmetric bit for bit (dx is the exact negation of dy), so computing both
// halves gives the same matrix as computing i < j and mirroring (the reference back-end).
//
// The host emulation (icrcage.icr.cuda_emulator) compiles this very file with g++ and
// -ffp-contract=off, and the CPU test suite compares its output with the numba kernels.
//
// THE HAND'S OPENING (icr.max_opening = D). With `opening` non-zero, a pair whose centres lie
// farther apart than D never enters S^0: d2 = 0; for c: dc = ca[c] - cb[c]; d2 += dc * dc, and the
// pair is dropped iff d2 > max2 (= D * D, computed on the host) -- the expression of
// icrcage.icr._kernels.centre_distance2, without FMA. The centres are the host's (numpy) element
// centroids, uploaded, so that every back-end compares the same numbers.

#ifndef ICR_K
#define ICR_K 3
#endif
#ifndef ICR_D
#define ICR_D 3
#endif

static __device__ __forceinline__ bool fc_elements(const double (&pa)[ICR_K][ICR_D],
                                                   const double (&na)[ICR_D],
                                                   const double *__restrict__ points,
                                                   const double *__restrict__ normals,
                                                   long long b, double cos2)
{
    const double *pb_base = points + b * (ICR_K * ICR_D);
    const double *nb = normals + b * ICR_D;
    for (int u = 0; u < ICR_K; ++u) {
        for (int v = 0; v < ICR_K; ++v) {
            const double *pb = pb_base + v * ICR_D;
            double s_a = 0.0;
            double s_b = 0.0;
            double l2 = 0.0;
            for (int c = 0; c < ICR_D; ++c) {
                double dy = __dsub_rn(pb[c], pa[u][c]);
                double dx = __dsub_rn(pa[u][c], pb[c]);
                s_a = __dadd_rn(s_a, __dmul_rn(dy, na[c]));
                s_b = __dadd_rn(s_b, __dmul_rn(dx, nb[c]));
                l2 = __dadd_rn(l2, __dmul_rn(dy, dy));
            }
            double lim = __dmul_rn(cos2, l2);
            if (!(__dmul_rn(s_a, s_a) > lim && __dmul_rn(s_b, s_b) > lim &&
                  __dmul_rn(s_a, s_b) > 0.0))
                return false;
        }
    }
    return true;
}

// out: (rows, w) words, rows = 64 w >= n; rows >= n are written as zero (padding).
// One thread per word (a, k): the 64 pairs (a, 64 k + t). Consecutive threads take consecutive
// rows a of the same word k, so that the 64 partners' data are the same for a whole warp
// (broadcast loads), and a's own extreme points stay in registers.
extern "C" __global__ void s0_words(const double *__restrict__ points,
                                    const double *__restrict__ normals,
                                    const double *__restrict__ centres,
                                    const unsigned char *__restrict__ degenerate,
                                    long long n, long long w, long long opening, double cos2,
                                    double max2, unsigned long long *__restrict__ out)
{
    const long long rows = 64 * w;
    const long long total = rows * w;
    const long long stride = (long long)gridDim.x * blockDim.x;
    for (long long idx = (long long)blockIdx.x * blockDim.x + threadIdx.x; idx < total;
         idx += stride) {
        const long long a = idx % rows;
        const long long k = idx / rows;
        unsigned long long word = 0ull;
        if (a < n && !degenerate[a]) {
            double pa[ICR_K][ICR_D];
            double na[ICR_D];
            for (int u = 0; u < ICR_K; ++u)
                for (int c = 0; c < ICR_D; ++c)
                    pa[u][c] = points[(a * ICR_K + u) * ICR_D + c];
            for (int c = 0; c < ICR_D; ++c)
                na[c] = normals[a * ICR_D + c];
            const long long base = k * 64;
            for (int t = 0; t < 64; ++t) {
                const long long b = base + t;
                if (b >= n)
                    break;
                if (b == a || degenerate[b])
                    continue;
                if (opening) {
                    double d2 = 0.0;
                    for (int c = 0; c < ICR_D; ++c) {
                        double dc = __dsub_rn(centres[a * ICR_D + c], centres[b * ICR_D + c]);
                        d2 = __dadd_rn(d2, __dmul_rn(dc, dc));
                    }
                    if (d2 > max2)
                        continue;
                }
                if (fc_elements(pa, na, points, normals, b, cos2))
                    word |= 1ull << t;
            }
        }
        out[a * w + k] = word;
    }
}
