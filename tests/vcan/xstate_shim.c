/*
 * LD_PRELOAD shim for Debian's linux.uml on hosts whose CPUs have a large
 * XSAVE area (AVX-512, AMX).
 *
 * UML 6.1 keeps each guest thread's FPU state in a fixed buffer (2696 bytes:
 * x87 to AVX-512 and PKRU) and writes it back with PTRACE_SETREGSET(NT_X86_XSTATE).  The host
 * kernel rejects a SETREGSET whose size is not the full XSAVE size with
 * EFAULT, so the guest's init dies at once ("ptrace set fp regs failed,
 * errno = 14").  This shim reads the target's full state, lays UML's part over
 * its beginning and writes the full size back.  Features beyond UML's buffer (AMX)
 * keep the host process's values; UML does not manage them anyway.
 *
 * Build: cc -shared -fPIC -O2 -o xstate_shim.so xstate_shim.c -ldl
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <cpuid.h>
#include <elf.h>
#include <stdarg.h>
#include <stdint.h>
#include <string.h>
#include <sys/ptrace.h>
#include <sys/types.h>
#include <sys/uio.h>

#ifndef NT_X86_XSTATE
#define NT_X86_XSTATE 0x202
#endif

#define XSAVE_HEADER_OFFSET 512

/* Features whose standard-format area lies wholly inside the first len bytes
 * (x87 and SSE live in the legacy area; the others per CPUID leaf 0xD). */
static uint64_t features_within(size_t len)
{
    uint64_t mask = 0x3;
    for (unsigned i = 2; i < 63; i++) {
        unsigned eax, ebx, ecx, edx;
        __cpuid_count(0xD, i, eax, ebx, ecx, edx);
        if (eax != 0 && (size_t)ebx + eax <= len)
            mask |= 1ULL << i;
    }
    return mask;
}

typedef long (*ptrace_fn)(enum __ptrace_request, pid_t, void *, void *);

static __thread unsigned char full_state[64 * 1024] __attribute__((aligned(64)));

long ptrace(enum __ptrace_request request, ...)
{
    static ptrace_fn real_ptrace;
    va_list ap;
    va_start(ap, request);
    pid_t pid = va_arg(ap, pid_t);
    void *addr = va_arg(ap, void *);
    void *data = va_arg(ap, void *);
    va_end(ap);

    if (!real_ptrace)
        real_ptrace = (ptrace_fn)dlsym(RTLD_NEXT, "ptrace");

    if (request == PTRACE_SETREGSET && (uintptr_t)addr == NT_X86_XSTATE && data) {
        struct iovec *uml = data;
        struct iovec full = {full_state, sizeof full_state};
        if (real_ptrace(PTRACE_GETREGSET, pid, addr, &full) == 0
            && uml->iov_len < full.iov_len
            && uml->iov_len >= XSAVE_HEADER_OFFSET + 16) {
            uint64_t host_bv, uml_bv;
            memcpy(&host_bv, full_state + XSAVE_HEADER_OFFSET, 8);
            memcpy(full_state, uml->iov_base, uml->iov_len);
            memcpy(&uml_bv, full_state + XSAVE_HEADER_OFFSET, 8);
            /* CPUID traps to the hypervisor in a VM: ask once per buffer length */
            static __thread size_t own_len;
            static __thread uint64_t own;
            if (own_len != uml->iov_len) {
                own = features_within(uml->iov_len);
                own_len = uml->iov_len;
            }
            uint64_t bv = (uml_bv & own) | (host_bv & ~own);
            memcpy(full_state + XSAVE_HEADER_OFFSET, &bv, 8);
            return real_ptrace(PTRACE_SETREGSET, pid, addr, &full);
        }
    }
    return real_ptrace(request, pid, addr, data);
}
