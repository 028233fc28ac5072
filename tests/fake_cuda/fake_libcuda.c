/* A fake NVIDIA driver (libcuda.so.1) for checking the cuda back-end's PyCUDA code on a machine
 * without a GPU: device memory is host memory, and a kernel launch runs the host emulation of the
 * kernel (icrcage.icr.cuda_emulator: the same .cu sources compiled with g++), looked up by name as
 * emulate_<kernel> in the shared library named by $ICR_FAKE_CUDA_KERNELS. Modules (the cubins nvcc
 * builds for SourceModule) are accepted and not run. Every other driver call fails with
 * CUDA_ERROR_NOT_SUPPORTED (801), so an unexpected call shows up as an error naming it.
 *
 * Build (tests/fake_cuda/run.sh does all this): gcc -shared -fPIC -Wl,-soname,libcuda.so.1
 *   -o libcuda.so.1 fake_libcuda.c stubs.c -ldl
 */
#include <dlfcn.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef int CUresult;
typedef int CUdevice;
typedef unsigned long long CUdeviceptr;
typedef void (*emulated_kernel)(unsigned int grid, unsigned int block, void **args);

static int the_context;
static int the_module;
static int depth;
static unsigned long long allocated;
static const unsigned long long TOTAL = 80ull << 30;

struct fake_function { emulated_kernel fn; char name[128]; };

CUresult cuInit(unsigned int flags) { (void)flags; return 0; }
CUresult cuDriverGetVersion(int *v) { *v = 13000; return 0; }
CUresult cuGetErrorName(CUresult e, const char **s) { (void)e; *s = "CUDA_ERROR_FAKE"; return 0; }
CUresult cuGetErrorString(CUresult e, const char **s)
{
    *s = e == 801 ? "operation not supported by the fake driver" : "fake driver error";
    return 0;
}
CUresult cuDeviceGetCount(int *n) { *n = 1; return 0; }
CUresult cuDeviceGet(CUdevice *d, int ordinal) { *d = 0; return ordinal == 0 ? 0 : 101; }
CUresult cuDeviceGetName(char *name, int len, CUdevice d)
{
    (void)d;
    snprintf(name, (size_t)len, "Fake GPU (host emulation)");
    return 0;
}
CUresult cuDeviceComputeCapability(int *major, int *minor, CUdevice d)
{
    (void)d;
    *major = 9;
    *minor = 0;
    return 0;
}
CUresult cuDeviceGetAttribute(int *v, int attrib, CUdevice d)
{
    (void)d;
    *v = attrib == 75 ? 9 : (attrib == 76 ? 0 : 1); /* compute capability 9.0 */
    return 0;
}
CUresult cuDeviceTotalMem_v2(size_t *bytes, CUdevice d) { (void)d; *bytes = TOTAL; return 0; }
CUresult cuDevicePrimaryCtxRetain(void **ctx, CUdevice d) { (void)d; *ctx = &the_context; return 0; }
CUresult cuDevicePrimaryCtxRelease_v2(CUdevice d) { (void)d; return 0; }
CUresult cuCtxPushCurrent_v2(void *ctx) { (void)ctx; ++depth; return 0; }
CUresult cuCtxPopCurrent_v2(void **ctx)
{
    if (depth == 0)
        return 201; /* CUDA_ERROR_INVALID_CONTEXT */
    --depth;
    if (ctx)
        *ctx = &the_context;
    return 0;
}
CUresult cuCtxGetDevice(CUdevice *d) { *d = 0; return depth ? 0 : 201; }
CUresult cuCtxSynchronize(void) { return depth ? 0 : 201; }
CUresult cuCtxGetApiVersion(void *ctx, unsigned int *v) { (void)ctx; *v = 13000; return 0; }
CUresult cuMemGetInfo_v2(size_t *free_bytes, size_t *total)
{
    *free_bytes = TOTAL - allocated;
    *total = TOTAL;
    return depth ? 0 : 201;
}
CUresult cuMemAlloc_v2(CUdeviceptr *p, size_t n)
{
    if (!depth)
        return 201;
    if (n == 0)
        return 1; /* CUDA_ERROR_INVALID_VALUE, as the real driver */
    void *q = malloc(n + sizeof(size_t));
    if (!q)
        return 2;
    memset(q, 0xA5, n + sizeof(size_t));
    *(size_t *)q = n;
    allocated += n;
    *p = (CUdeviceptr)(uintptr_t)((char *)q + sizeof(size_t));
    return 0;
}
CUresult cuMemFree_v2(CUdeviceptr p)
{
    char *q = (char *)(uintptr_t)p - sizeof(size_t);
    allocated -= *(size_t *)q;
    free(q);
    return 0;
}
CUresult cuMemcpyHtoD_v2(CUdeviceptr dst, const void *src, size_t n)
{
    memcpy((void *)(uintptr_t)dst, src, n);
    return depth ? 0 : 201;
}
CUresult cuMemcpyDtoH_v2(void *dst, CUdeviceptr src, size_t n)
{
    memcpy(dst, (const void *)(uintptr_t)src, n);
    return depth ? 0 : 201;
}
CUresult cuModuleLoadData(void **m, const void *image) { (void)image; *m = &the_module; return 0; }
CUresult cuModuleLoadDataEx(void **m, const void *image, unsigned int n, void *opts, void **vals)
{
    (void)image; (void)n; (void)opts; (void)vals;
    *m = &the_module;
    return depth ? 0 : 201;
}
CUresult cuModuleUnload(void *m) { (void)m; return 0; }
CUresult cuModuleGetFunction(void **f, void *m, const char *name)
{
    (void)m;
    static void *lib;
    if (!lib) {
        const char *path = getenv("ICR_FAKE_CUDA_KERNELS");
        lib = path ? dlopen(path, RTLD_NOW) : NULL;
        if (!lib)
            return 500; /* CUDA_ERROR_NOT_FOUND */
    }
    char sym[160];
    snprintf(sym, sizeof sym, "emulate_%s", name);
    emulated_kernel fn = (emulated_kernel)dlsym(lib, sym);
    if (!fn)
        return 500;
    struct fake_function *ff = calloc(1, sizeof *ff);
    ff->fn = fn;
    snprintf(ff->name, sizeof ff->name, "%s", name);
    *f = ff;
    return 0;
}
CUresult cuFuncSetBlockShape(void *f, int x, int y, int z) { (void)f; (void)x; (void)y; (void)z; return 0; }
CUresult cuFuncGetAttribute(int *v, int attrib, void *f) { (void)attrib; (void)f; *v = 0; return 0; }
CUresult cuLaunchKernel(void *f, unsigned int gx, unsigned int gy, unsigned int gz, unsigned int bx,
                        unsigned int by, unsigned int bz, unsigned int shared, void *stream,
                        void **params, void **extra)
{
    (void)shared; (void)stream;
    if (!depth)
        return 201;
    if (gy != 1 || gz != 1 || by != 1 || bz != 1 || params != NULL || extra == NULL)
        return 1;
    /* extra = {CU_LAUNCH_PARAM_BUFFER_POINTER (1), buf, CU_LAUNCH_PARAM_BUFFER_SIZE (2), &size,
     *          CU_LAUNCH_PARAM_END (0)}: every parameter of the ICR kernels is 8 bytes. */
    char *buf = NULL;
    size_t size = 0;
    for (int i = 0; extra[i] != NULL; i += 2) {
        if (extra[i] == (void *)1)
            buf = (char *)extra[i + 1];
        else if (extra[i] == (void *)2)
            size = *(size_t *)extra[i + 1];
    }
    if (!buf || size % 8 != 0 || size / 8 > 16)
        return 1;
    void *args[16];
    for (size_t i = 0; i < size / 8; ++i)
        args[i] = buf + 8 * i;
    ((struct fake_function *)f)->fn(gx, bx, args);
    return 0;
}
