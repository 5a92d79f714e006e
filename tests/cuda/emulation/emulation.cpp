// The host emulation of the CUDA runtime (cuda_runtime.h says what): registered device memory,
// and blocks run as one fiber per thread, switched by hand at collectives.
#include "cuda_runtime.h"

#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

#if !defined(__x86_64__)
#error "the CUDA emulation switches fibers with x86-64 code"
#endif

#if defined(__SANITIZE_ADDRESS__)
#include <sanitizer/asan_interface.h>
#define DAMA_UNPOISON(p, n) ASAN_UNPOISON_MEMORY_REGION((p), (n))
#else
#define DAMA_UNPOISON(p, n) static_cast<void>(0)
#endif

// Saves the callee-saved registers and the stack pointer into *save_sp, loads load_sp and
// returns into the fiber saved there (x86-64 System V).
extern "C" void dama_emulation_switch(void** save_sp, void* load_sp);
asm(R"(
  .text
  .globl dama_emulation_switch
  .type dama_emulation_switch, @function
dama_emulation_switch:
  pushq %rbp
  pushq %rbx
  pushq %r12
  pushq %r13
  pushq %r14
  pushq %r15
  movq %rsp, (%rdi)
  movq %rsi, %rsp
  popq %r15
  popq %r14
  popq %r13
  popq %r12
  popq %rbx
  popq %rbp
  ret
  .size dama_emulation_switch, .-dama_emulation_switch
  .section .note.GNU-stack, "", @progbits
  .text
)");

namespace dama::cuda_emulation {
namespace {

constexpr int kWarp = 32;
constexpr int kMaxThreads = 1024;
constexpr size_t kStackBytes = size_t{256} << 10;  // the kernels keep whole slots in locals

// ---- device memory -----------------------------------------------------------------------------

std::mutex memory_mutex;
std::map<const char*, size_t> allocations;  // base → bytes
cudaError_t last_error = cudaSuccess;

cudaError_t record(cudaError_t e) {
  if (e != cudaSuccess) last_error = e;
  return e;
}

bool inside_allocation(const void* p, size_t bytes) {
  std::lock_guard<std::mutex> lock(memory_mutex);
  const char* c = static_cast<const char*>(p);
  auto it = allocations.upper_bound(c);
  if (it == allocations.begin()) return false;
  --it;
  return c >= it->first && c + bytes <= it->first + it->second;
}

// ---- fibers ------------------------------------------------------------------------------------

enum class State { kReady, kAtBlockBarrier, kAtWarpCollective, kDone };

struct Fiber {
  std::unique_ptr<char[]> stack;
  void* sp = nullptr;
  State state = State::kDone;
  ThreadPosition position{};
  BlockOp block_op = BlockOp::kSync;
  WarpOp warp_op = WarpOp::kAny;
  uint64_t value = 0;  // what the thread brings to the collective; then what it gets back
  int delta = 0;
};

struct Launch {
  void (*body)(void*) = nullptr;
  void* context = nullptr;
  std::vector<Fiber> fibers;
  Fiber* current = nullptr;
  void* scheduler_sp = nullptr;
};
Launch running;

[[noreturn]] void fiber_main() {
  running.body(running.context);
  running.current->state = State::kDone;
  dama_emulation_switch(&running.current->sp, running.scheduler_sp);
  std::abort();  // a finished fiber is never resumed
}

// A fresh stack whose first switch "returns" into fiber_main with the ABI's alignment.
void reset(Fiber& f) {
  if (!f.stack) f.stack.reset(new char[kStackBytes]);
  // Frames of a fiber abandoned mid-kernel (a launch that failed) leave their red zones behind.
  DAMA_UNPOISON(f.stack.get(), kStackBytes);
  char* top = f.stack.get() + kStackBytes;
  top -= reinterpret_cast<uintptr_t>(top) % 16;
  auto* frame = reinterpret_cast<void**>(top);
  *--frame = nullptr;                               // fiber_main's own return address
  *--frame = reinterpret_cast<void*>(&fiber_main);  // where the switch returns
  for (int r = 0; r < 6; ++r) *--frame = nullptr;   // rbp, rbx, r12–r15
  f.sp = frame;
  f.state = State::kReady;
}

// Back to the scheduler until the collective is complete.
void wait() {
  Fiber* f = running.current;
  dama_emulation_switch(&f->sp, running.scheduler_sp);
}

std::string where(const Fiber& f) {
  const ThreadPosition& p = f.position;
  return "block (" + std::to_string(p.block.x) + "," + std::to_string(p.block.y) + "," +
         std::to_string(p.block.z) + ") thread (" + std::to_string(p.thread.x) + "," +
         std::to_string(p.thread.y) + "," + std::to_string(p.thread.z) + ")";
}

// The lanes of one warp, all at the same collective: each gets its result.
void release_warp(Fiber* lanes, int count) {
  uint64_t values[kWarp], any = 0;
  for (int l = 0; l < count; ++l) any |= values[l] = lanes[l].value;
  for (int l = 0; l < count; ++l) {
    Fiber& f = lanes[l];
    const int source = l + f.delta;
    f.value = f.warp_op == WarpOp::kAny ? uint64_t{any != 0}
              : source < count          ? values[source]
                                        : values[l];
    f.state = State::kReady;
  }
}

// Releases every warp whose lanes have all reached the same collective; false if none. Every
// fiber has run until it waits or ends.
bool release_warps(Fiber* fibers, int n) {
  bool released = false;
  for (int first = 0; first < n; first += kWarp) {
    Fiber* lanes = fibers + first;
    const int count = std::min(kWarp, n - first);
    int arrived = 0;
    for (int l = 0; l < count; ++l) arrived += lanes[l].state == State::kAtWarpCollective;
    if (arrived == 0) continue;
    for (int l = 0; l < count; ++l) {
      if (lanes[l].state != State::kAtWarpCollective || lanes[l].warp_op != lanes[0].warp_op) {
        throw std::runtime_error("a warp collective that not every lane reaches (" +
                                 where(lanes[l]) + ")");
      }
    }
    release_warp(lanes, count);
    released = true;
  }
  return released;
}

// Releases the block barrier once every live thread has reached it; false if it cannot.
bool release_block(Fiber* fibers, int n) {
  int count = 0;
  const Fiber* first = nullptr;
  for (int t = 0; t < n; ++t) {
    const Fiber& f = fibers[t];
    if (f.state == State::kDone) continue;
    if (f.state != State::kAtBlockBarrier) return false;
    if (first && f.block_op != first->block_op) {
      throw std::runtime_error("threads of one block wait at different barriers (" + where(f) +
                               ")");
    }
    first = first ? first : &f;
    count += static_cast<int>(f.value);
  }
  for (int t = 0; t < n; ++t) {
    if (fibers[t].state == State::kDone) continue;
    fibers[t].value = static_cast<uint64_t>(count);
    fibers[t].state = State::kReady;
  }
  return first != nullptr;
}

// Whether fibers run in descending thread order (DAMA_CUDA_EMULATION_ORDER=descending): a
// thread that reads what a lower thread writes without a barrier between reads it too early in
// ascending order only, one that reads a higher thread's in descending order only.
bool descending_order() {
  static const bool descending = [] {
    const char* order = std::getenv("DAMA_CUDA_EMULATION_ORDER");
    return order != nullptr && std::string(order) == "descending";
  }();
  return descending;
}

// Runs every fiber until it waits or ends, releases what can be released, and again, until all
// have ended.
void run_block(Launch& l, dim3 grid, dim3 block, uint3 block_index) {
  const int n = static_cast<int>(block.x * block.y * block.z);
  Fiber* fibers = l.fibers.data();
  for (int t = 0; t < n; ++t) {
    reset(fibers[t]);
    const unsigned u = static_cast<unsigned>(t);
    fibers[t].position = {
        {u % block.x, u / block.x % block.y, u / (block.x * block.y)}, block_index, block, grid};
  }
  for (;;) {
    bool live = false;
    const bool descending = descending_order();
    for (int k = 0; k < n; ++k) {
      Fiber& f = fibers[descending ? n - 1 - k : k];
      if (f.state != State::kReady) continue;
      l.current = &f;
      dama_emulation_switch(&l.scheduler_sp, f.sp);
    }
    l.current = nullptr;
    for (int t = 0; t < n; ++t) live = live || fibers[t].state != State::kDone;
    if (!live) return;
    if (release_warps(fibers, n)) continue;
    if (release_block(fibers, n)) continue;
    throw std::runtime_error("a barrier that not every thread of the block reaches");
  }
}

}  // namespace

bool is_device_range(const void* p, size_t bytes) {
  return inside_allocation(p, bytes);
}

void fail(const char* what) {
  std::fprintf(stderr, "CUDA emulation: %s\n", what);
  std::abort();
}

const ThreadPosition& position() {
  if (!running.current) fail("a device built-in outside a kernel");
  return running.current->position;
}

int block_collective(BlockOp op, int predicate) {
  Fiber* f = running.current;
  if (!f) fail("__syncthreads outside a kernel");
  f->block_op = op;
  f->value = static_cast<uint64_t>(predicate);
  f->state = State::kAtBlockBarrier;
  wait();
  return static_cast<int>(f->value);
}

uint64_t warp_collective(WarpOp op, unsigned mask, uint64_t value, int delta) {
  Fiber* f = running.current;
  if (!f) fail("a warp collective outside a kernel");
  if (mask != 0xffffffffu) fail("only full-warp masks are emulated");
  f->warp_op = op;
  f->value = value;
  f->delta = delta;
  f->state = State::kAtWarpCollective;
  wait();
  return f->value;
}

cudaError_t launch(dim3 grid, dim3 block, void (*body)(void*), void* context) {
  const uint64_t threads = uint64_t{block.x} * block.y * block.z;
  if (grid.x == 0 || grid.y == 0 || grid.z == 0 || threads == 0 || threads > kMaxThreads ||
      block.z > 64 || grid.y > 65535 || grid.z > 65535) {
    return record(cudaErrorInvalidConfiguration);
  }
  if (running.body) fail("a launch from inside a kernel");
  running.body = body;
  running.context = context;
  if (running.fibers.size() < threads) running.fibers.resize(threads);
  try {
    for (unsigned z = 0; z < grid.z; ++z) {
      for (unsigned y = 0; y < grid.y; ++y) {
        for (unsigned x = 0; x < grid.x; ++x) run_block(running, grid, block, {x, y, z});
      }
    }
  } catch (const std::runtime_error& e) {
    std::fprintf(stderr, "CUDA emulation: %s\n", e.what());
    running.body = nullptr;
    return record(cudaErrorLaunchFailure);
  }
  running.body = nullptr;
  return cudaSuccess;
}

}  // namespace dama::cuda_emulation

using dama::cuda_emulation::inside_allocation;
using dama::cuda_emulation::record;

const char* cudaGetErrorString(cudaError_t e) {
  switch (e) {
    case cudaSuccess:
      return "no error";
    case cudaErrorInvalidValue:
      return "invalid argument";
    case cudaErrorMemoryAllocation:
      return "out of memory";
    case cudaErrorInvalidConfiguration:
      return "invalid configuration argument";
    case cudaErrorLaunchFailure:
      return "unspecified launch failure";
  }
  return "unknown error";
}

cudaError_t cudaGetLastError() {
  const cudaError_t e = dama::cuda_emulation::last_error;
  dama::cuda_emulation::last_error = cudaSuccess;
  return e;
}

cudaError_t cudaGetDeviceCount(int* count) {
  *count = 1;
  return cudaSuccess;
}

cudaError_t cudaGetDevice(int* device) {
  *device = 0;
  return cudaSuccess;
}

cudaError_t cudaSetDevice(int device) {
  return device == 0 ? cudaSuccess : record(cudaErrorInvalidValue);
}

cudaError_t cudaGetDeviceProperties(cudaDeviceProp* p, int device) {
  if (device != 0) return record(cudaErrorInvalidValue);
  std::snprintf(p->name, sizeof p->name, "%s", "host emulation of CUDA");
  p->major = 9;
  p->minor = 0;
  return cudaSuccess;
}

struct CUmemPoolHandle_st {
  uint64_t release_threshold = 0;  // CUDA's default: freed memory goes back at each sync
};
static CUmemPoolHandle_st default_pool;

cudaError_t cudaDeviceGetDefaultMemPool(cudaMemPool_t* pool, int device) {
  if (device != 0) return record(cudaErrorInvalidValue);
  *pool = &default_pool;
  return cudaSuccess;
}

cudaError_t cudaMemPoolSetAttribute(cudaMemPool_t pool, cudaMemPoolAttr attr, void* value) {
  if (pool != &default_pool || attr != cudaMemPoolAttrReleaseThreshold || !value) {
    return record(cudaErrorInvalidValue);
  }
  std::memcpy(&pool->release_threshold, value, sizeof(uint64_t));
  return cudaSuccess;
}

cudaError_t cudaMemPoolGetAttribute(cudaMemPool_t pool, cudaMemPoolAttr attr, void* value) {
  if (pool != &default_pool || attr != cudaMemPoolAttrReleaseThreshold || !value) {
    return record(cudaErrorInvalidValue);
  }
  std::memcpy(value, &pool->release_threshold, sizeof(uint64_t));
  return cudaSuccess;
}

cudaError_t cudaMalloc(void** p, size_t bytes) {
  *p = nullptr;
  if (bytes == 0) return cudaSuccess;
  // Exactly `bytes`: under AddressSanitizer a kernel reading one element past a buffer is caught.
  void* block = nullptr;
  if (posix_memalign(&block, 256, bytes) != 0) return record(cudaErrorMemoryAllocation);
  char* memory = static_cast<char*>(block);
  std::memset(memory, 0xff, bytes);
  std::lock_guard<std::mutex> lock(dama::cuda_emulation::memory_mutex);
  dama::cuda_emulation::allocations[memory] = bytes;
  *p = memory;
  return cudaSuccess;
}

cudaError_t cudaFree(void* p) {
  if (!p) return cudaSuccess;
  std::lock_guard<std::mutex> lock(dama::cuda_emulation::memory_mutex);
  if (dama::cuda_emulation::allocations.erase(static_cast<char*>(p)) == 0) {
    return record(cudaErrorInvalidValue);
  }
  std::free(p);
  return cudaSuccess;
}

cudaError_t cudaMallocAsync(void** p, size_t bytes, cudaStream_t) {
  return cudaMalloc(p, bytes);
}

cudaError_t cudaFreeAsync(void* p, cudaStream_t) {
  return cudaFree(p);
}

cudaError_t cudaMemcpy(void* dst, const void* src, size_t bytes, cudaMemcpyKind kind) {
  if (bytes == 0) return cudaSuccess;
  const bool dst_device = inside_allocation(dst, bytes), src_device = inside_allocation(src, bytes);
  const bool want_dst = kind == cudaMemcpyHostToDevice || kind == cudaMemcpyDeviceToDevice;
  const bool want_src = kind == cudaMemcpyDeviceToHost || kind == cudaMemcpyDeviceToDevice;
  if (dst_device != want_dst || src_device != want_src) return record(cudaErrorInvalidValue);
  std::memmove(dst, src, bytes);
  return cudaSuccess;
}

cudaError_t cudaMemcpyAsync(void* dst, const void* src, size_t bytes, cudaMemcpyKind kind,
                            cudaStream_t) {
  return cudaMemcpy(dst, src, bytes, kind);
}

cudaError_t cudaMemsetAsync(void* p, int value, size_t bytes, cudaStream_t) {
  if (bytes == 0) return cudaSuccess;
  if (!inside_allocation(p, bytes)) return record(cudaErrorInvalidValue);
  std::memset(p, value, bytes);
  return cudaSuccess;
}

cudaError_t cudaDeviceSynchronize() {
  return cudaSuccess;
}

cudaError_t cudaStreamSynchronize(cudaStream_t) {
  return cudaSuccess;
}
