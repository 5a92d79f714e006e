#pragma once
// Process-wide heap policy for long optimisations.

namespace dama {

// Keeps freed heap memory inside the process instead of handing it back to the kernel, so that the
// large per-iteration buffers of rendering and autograd reuse pages instead of faulting fresh
// zeroed ones in every step (a third of a reconstruction's time on glibc's defaults). Resident
// memory then stays at its peak. Call once at start-up, before the heavy work; a no-op where the
// C library has no such switches.
void retain_freed_memory();

}  // namespace dama
