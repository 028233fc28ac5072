// Host emulation of the few CUDA built-ins the ICR kernels use, so that g++ compiles the very
// same .cu sources for the CPU (icrcage.icr.cuda_emulator; tests without a GPU).
//
// The kernels are grid-stride loops over independent outputs that communicate through atomics
// only, so running their threads one after the other gives what the GPU gives. Doubles: the
// round-to-nearest intrinsics are plain IEEE operations; build with -ffp-contract=off so that
// g++ fuses nothing either.
#pragma once

#include <cstddef>
#include <cstdint>
#include <utility>

struct icr_dim3 {
    unsigned int x, y, z;
};

static icr_dim3 threadIdx, blockIdx, blockDim, gridDim;

#define __global__
#define __device__
#define __forceinline__ inline

static inline int __popcll(unsigned long long x) { return __builtin_popcountll(x); }
static inline int __ffsll(long long x) { return __builtin_ffsll(x); }
static inline double __dmul_rn(double a, double b) { return a * b; }
static inline double __dadd_rn(double a, double b) { return a + b; }
static inline double __dsub_rn(double a, double b) { return a - b; }

static inline unsigned long long atomicAdd(unsigned long long *p, unsigned long long v)
{
    unsigned long long old = *p;
    *p = old + v;
    return old;
}
static inline unsigned long long atomicMax(unsigned long long *p, unsigned long long v)
{
    unsigned long long old = *p;
    if (v > old)
        *p = v;
    return old;
}
static inline unsigned long long atomicMin(unsigned long long *p, unsigned long long v)
{
    unsigned long long old = *p;
    if (v < old)
        *p = v;
    return old;
}

// launch(kernel, grid, block, args): every thread of a 1-D grid, one after the other. `args` holds
// one pointer per kernel parameter, to its value (the layout of cuLaunchKernel's kernelParams).
template <typename... A, std::size_t... I>
static inline void icr_call(void (*kernel)(A...), void **args, std::index_sequence<I...>)
{
    kernel(*static_cast<A *>(args[I])...);
}

template <typename... A>
static inline void icr_launch(void (*kernel)(A...), unsigned int grid, unsigned int block,
                              void **args)
{
    gridDim = {grid, 1, 1};
    blockDim = {block, 1, 1};
    for (unsigned int b = 0; b < grid; ++b) {
        for (unsigned int t = 0; t < block; ++t) {
            blockIdx = {b, 0, 0};
            threadIdx = {t, 0, 0};
            icr_call(kernel, args, std::index_sequence_for<A...>{});
        }
    }
}

#define ICR_EMULATE(name)                                                                         \
    extern "C" void emulate_##name(unsigned int grid, unsigned int block, void **args)           \
    {                                                                                             \
        icr_launch(name, grid, block, args);                                                      \
    }
