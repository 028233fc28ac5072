// The level loop of the cuda back-end (see icrcage/icr/cuda.py for the order of the launches).
//
// Bit matrices have rows = 64 w rows of w words (w = ceil(n / 64)); rows n .. rows-1 are padding
// and stay zero. Element j of row i is bit j & 63 of word j >> 6. Indices are the caller's.
//
//   P   pair matrix of level h: bit (i, j) set iff (B_h(i), B_h(j)) is an ICR (symmetric);
//   A   balls: row i is B_h(i), the elements within adjacency distance h of i;
//   P_{h+1} = E (E P_h)^T with E the erosion of every row by the closed 1-ring (the AND of the
//   rows of i and of its neighbours), A_{h+1} = the dilation of A_h (the OR over the same rows).
//
// Every kernel is a grid-stride loop over independent outputs, without shared memory, warp
// intrinsics or __syncthreads: threads communicate through atomics only (commutative), so the
// result does not depend on the launch configuration or on the order threads run in, and the
// host emulation (icrcage.icr.cuda_emulator) can run the very same source serially with g++.
//
// Per-level statistics, `stats` (8 unsigned 64-bit words):
//   [0] sum over rows of the row's partner count (= 2 x pairs), [1] best 3Q key,
//   [2] best pair packed (i << 32) | j, ties to the lowest i then j (atomicMin), [3] n1, [4] n2,
//   [5] 1 when some paired element's ball grows at the next level (else the run is saturated).

#define ICR_ALL_IDX(total)                                                                        \
    for (long long idx = (long long)blockIdx.x * blockDim.x + threadIdx.x; idx < (total);         \
         idx += (long long)gridDim.x * blockDim.x)

#define ICR_NONE 0xFFFFFFFFFFFFFFFFull

// A_0 = identity (B_0(i) = {i}).
extern "C" __global__ void init_identity(long long n, long long w,
                                         unsigned long long *__restrict__ balls)
{
    const long long total = 64 * w * w;
    ICR_ALL_IDX(total) {
        const long long i = idx / w;
        const long long k = idx % w;
        balls[idx] = (i < n && k == (i >> 6)) ? (1ull << (i & 63)) : 0ull;
    }
}

extern "C" __global__ void init_rows(long long n, long long *__restrict__ size_h,
                                     long long *__restrict__ size_next,
                                     unsigned long long *__restrict__ row_count,
                                     unsigned long long *__restrict__ row_best,
                                     long long *__restrict__ element_key)
{
    ICR_ALL_IDX(n) {
        size_h[idx] = 1;  // |B_0(i)|
        size_next[idx] = 0;
        row_count[idx] = 0ull;
        row_best[idx] = 0ull;
        element_key[idx] = -1;
    }
}

extern "C" __global__ void reset_stats(unsigned long long *__restrict__ stats)
{
    if (blockIdx.x == 0 && threadIdx.x == 0) {
        stats[0] = 0ull;
        stats[1] = 0ull;
        stats[2] = ICR_NONE;
        stats[3] = 0ull;
        stats[4] = 0ull;
        stats[5] = 0ull;
        stats[6] = 0ull;
        stats[7] = 0ull;
    }
}

// Per non-zero word of row a: its partners' count and its best partner b (largest ball, then
// lowest index), folded into the row's totals with atomics. The best partner is packed as
// (|B_h(b)| << 32) | (2^32 - 1 - b) so that the largest packed value is the largest ball, then the
// lowest b. With |B_h(a)| fixed, 3Q = 4 (N_a + N_b) - 3 |N_a - N_b| grows strictly with N_b,
// so this partner gives the row's best quality, and the lowest index gives the lowest (i, j).
extern "C" __global__ void scan_words(long long n, long long w,
                                      const unsigned long long *__restrict__ pairs,
                                      const long long *__restrict__ size_h,
                                      unsigned long long *__restrict__ row_count,
                                      unsigned long long *__restrict__ row_best)
{
    const long long total = n * w;
    ICR_ALL_IDX(total) {
        unsigned long long word = pairs[idx];
        if (word == 0ull)
            continue;
        const long long a = idx / w;
        const long long base = (idx % w) * 64;
        const unsigned long long count = (unsigned long long)__popcll(word);
        long long best_n = -1;
        long long best_b = 0;
        while (word != 0ull) {
            const long long b = base + (__ffsll((long long)word) - 1);
            word &= word - 1ull;
            const long long nb = size_h[b];
            if (nb > best_n) {  // bits come in increasing b: the first of the largest is lowest
                best_n = nb;
                best_b = b;
            }
        }
        const unsigned long long packed =
            ((unsigned long long)best_n << 32) | (0xFFFFFFFFull - (unsigned long long)best_b);
        atomicAdd(&row_count[a], count);
        atomicMax(&row_best[a], packed);
    }
}

// Per row: its best pair and quality, the per-element map, and the level's totals. Clears the
// row accumulators for the next level.
extern "C" __global__ void finish_rows(long long n, const long long *__restrict__ size_h,
                                       unsigned long long *__restrict__ row_count,
                                       unsigned long long *__restrict__ row_best,
                                       long long *__restrict__ row_key,
                                       unsigned long long *__restrict__ row_ij,
                                       long long *__restrict__ element_key,
                                       unsigned long long *__restrict__ stats)
{
    ICR_ALL_IDX(n) {
        const unsigned long long count = row_count[idx];
        const unsigned long long best = row_best[idx];
        row_count[idx] = 0ull;
        row_best[idx] = 0ull;
        if (count == 0ull) {
            row_key[idx] = -1;
            continue;
        }
        const long long nb = (long long)(best >> 32);
        const long long b = (long long)(0xFFFFFFFFull - (best & 0xFFFFFFFFull));
        const long long na = size_h[idx];
        const long long diff = na > nb ? na - nb : nb - na;
        const long long key = 4 * (na + nb) - 3 * diff;  // 3 Q, alpha = 4/3
        const long long i = idx < b ? idx : b;
        const long long j = idx < b ? b : idx;
        row_key[idx] = key;
        row_ij[idx] = ((unsigned long long)i << 32) | (unsigned long long)j;
        if (key > element_key[idx])
            element_key[idx] = key;
        atomicAdd(&stats[0], count);
        atomicMax(&stats[1], (unsigned long long)key);  // key >= N_a + N_b > 0
    }
}

// The level's best pair: the lowest (i, j) among the rows whose key is the level's best.
extern "C" __global__ void pick_rows(long long n, const long long *__restrict__ row_key,
                                     const unsigned long long *__restrict__ row_ij,
                                     unsigned long long *__restrict__ stats)
{
    const long long best = (long long)stats[1];
    ICR_ALL_IDX(n) {
        if (row_key[idx] >= 0 && row_key[idx] == best)
            atomicMin(&stats[2], row_ij[idx]);
    }
}

// dst_i = OR of src_j over j in {i} + neighbours(i); size_next[i] += popcount (size_next is zero
// on entry). Rows >= n are written as zero.
extern "C" __global__ void dilate_words(long long n, long long w,
                                        const long long *__restrict__ adj_ptr,
                                        const long long *__restrict__ adj_idx,
                                        const unsigned long long *__restrict__ src,
                                        unsigned long long *__restrict__ dst,
                                        long long *__restrict__ size_next)
{
    const long long total = 64 * w * w;
    ICR_ALL_IDX(total) {
        const long long i = idx / w;
        const long long k = idx % w;
        unsigned long long word = 0ull;
        if (i < n) {
            word = src[idx];
            for (long long q = adj_ptr[i]; q < adj_ptr[i + 1]; ++q)
                word |= src[adj_idx[q] * w + k];
            if (word != 0ull)
                atomicAdd((unsigned long long *)&size_next[i], (unsigned long long)__popcll(word));
        }
        dst[idx] = word;
    }
}

// Per row: does a paired element's ball still grow (saturation test), and the sizes of the level's
// best pair. Clears size_h, which becomes the next level's size_next accumulator.
extern "C" __global__ void grow_rows(long long n, const long long *__restrict__ row_key,
                                     long long *__restrict__ size_h,
                                     const long long *__restrict__ size_next,
                                     unsigned long long *__restrict__ stats)
{
    const unsigned long long ij = stats[2];
    ICR_ALL_IDX(n) {
        const long long sh = size_h[idx];
        size_h[idx] = 0;
        if (row_key[idx] >= 0 && size_next[idx] != sh)
            atomicMax(&stats[5], 1ull);
        if (ij != ICR_NONE) {
            if ((unsigned long long)idx == (ij >> 32))
                stats[3] = (unsigned long long)sh;
            if ((unsigned long long)idx == (ij & 0xFFFFFFFFull))
                stats[4] = (unsigned long long)sh;
        }
    }
}

// dst_i = AND of src_j over j in {i} + neighbours(i), word by word. Rows >= n are written as zero.
extern "C" __global__ void erode_words(long long n, long long w,
                                       const long long *__restrict__ adj_ptr,
                                       const long long *__restrict__ adj_idx,
                                       const unsigned long long *__restrict__ src,
                                       unsigned long long *__restrict__ dst)
{
    const long long total = 64 * w * w;
    ICR_ALL_IDX(total) {
        const long long i = idx / w;
        const long long k = idx % w;
        unsigned long long word = 0ull;
        if (i < n) {
            word = src[idx];
            for (long long q = adj_ptr[i]; q < adj_ptr[i + 1] && word != 0ull; ++q)
                word &= src[adj_idx[q] * w + k];
        }
        dst[idx] = word;
    }
}

// dst = src^T for square (rows x rows) bit matrices: bit r of dst row c is bit c of src row r.
// One thread per destination word (row r, word x): its 64 bits come from bit r & 63 of word r >> 6
// of the source rows 64 x .. 64 x + 63. Consecutive threads take consecutive rows r, so a warp
// reads the same 64 source words (broadcast loads).
extern "C" __global__ void transpose_words(long long w,
                                           const unsigned long long *__restrict__ src,
                                           unsigned long long *__restrict__ dst)
{
    const long long rows = 64 * w;
    const long long total = rows * w;
    ICR_ALL_IDX(total) {
        const long long r = idx % rows;
        const long long x = idx / rows;
        const unsigned long long *col = src + (x * 64) * w + (r >> 6);
        const int bit = (int)(r & 63);
        unsigned long long word = 0ull;
        for (int t = 0; t < 64; ++t)
            word |= ((col[t * w] >> bit) & 1ull) << t;
        dst[r * w + x] = word;
    }
}
