#include "dama/core/allocator.h"

#include <climits>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace dama {

void retain_freed_memory() {
#if defined(__GLIBC__)
  // Blocks above the mmap threshold (at most 32 MiB) would otherwise be mapped and unmapped on
  // every allocation; with mmap off they come from the heap, which is never trimmed.
  mallopt(M_MMAP_MAX, 0);
  mallopt(M_TRIM_THRESHOLD, INT_MAX);
  mallopt(M_TOP_PAD, 256 << 20);
#endif
}

}  // namespace dama
