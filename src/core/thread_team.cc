#include "imbue/core/thread_team.h"

#include <chrono>
#include <stdexcept>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif

namespace imbue {
namespace {

inline void CpuRelax() {
#if defined(__x86_64__) || defined(__i386__)
  _mm_pause();
#else
  std::this_thread::yield();
#endif
}

// Polls done() for up to ThreadTeam::kSpinMicros; true if it became true.
template <class Done>
bool SpinUntil(Done done) {
  using Clock = std::chrono::steady_clock;
  const Clock::time_point deadline = Clock::now() + std::chrono::microseconds(ThreadTeam::kSpinMicros);
  for (;;) {
    // The clock is read once per 64 polls: a poll is a load and a pause.
    for (int k = 0; k < 64; ++k) {
      if (done()) return true;
      CpuRelax();
    }
    if (Clock::now() >= deadline) return done();
  }
}

}  // namespace

ThreadTeam::ThreadTeam(int size) : size_(size) {
  if (size < 1) throw std::invalid_argument("ThreadTeam: size must be at least 1");
  workers_.reserve(size - 1);
  for (int member = 1; member < size; ++member) workers_.emplace_back([this, member] { WorkerLoop(member); });
}

ThreadTeam::~ThreadTeam() { Stop(); }

ThreadTeam& ThreadTeam::operator=(const ThreadTeam& other) {
  if (this == &other || other.size_ == size_) return *this;
  Stop();
  size_ = other.size_;
  stopping_.store(false);
  workers_.reserve(size_ - 1);
  for (int member = 1; member < size_; ++member) workers_.emplace_back([this, member] { WorkerLoop(member); });
  return *this;
}

void ThreadTeam::Stop() {
  if (workers_.empty()) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_.store(true, std::memory_order_relaxed);
    generation_.fetch_add(1, std::memory_order_release);
  }
  work_ready_.notify_all();
  for (std::thread& worker : workers_) worker.join();
  workers_.clear();
}

void ThreadTeam::RunShare(int member) {
  try {
    for (int i = member; i < items_; i += size_) call_(context_, i);
  } catch (...) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!error_) error_ = std::current_exception();
  }
}

void ThreadTeam::Run(int n, void* context, Call call) {
  context_ = context;
  call_ = call;
  items_ = n;
  error_ = nullptr;
  pending_.store(static_cast<int>(workers_.size()), std::memory_order_relaxed);
  {
    // Under the mutex so that a worker between its last poll and its sleep
    // cannot miss the change.
    std::lock_guard<std::mutex> lock(mutex_);
    generation_.fetch_add(1, std::memory_order_release);
  }
  work_ready_.notify_all();

  RunShare(0);

  auto all_done = [this] { return pending_.load(std::memory_order_acquire) == 0; };
  if (!SpinUntil(all_done)) {
    std::unique_lock<std::mutex> lock(mutex_);
    work_done_.wait(lock, all_done);
  }
  if (error_) {
    std::exception_ptr error = error_;
    error_ = nullptr;
    std::rethrow_exception(error);
  }
}

void ThreadTeam::WorkerLoop(int member) {
  uint64_t seen = 0;
  for (;;) {
    auto changed = [&] { return generation_.load(std::memory_order_acquire) != seen; };
    if (!SpinUntil(changed)) {
      std::unique_lock<std::mutex> lock(mutex_);
      work_ready_.wait(lock, changed);
    }
    seen = generation_.load(std::memory_order_acquire);
    if (stopping_.load(std::memory_order_relaxed)) return;  // Set before the generation moved on.
    RunShare(member);
    if (pending_.fetch_sub(1, std::memory_order_acq_rel) == 1) {
      // The caller may be asleep: wake it under the mutex so the wake-up
      // cannot fall between its check and its wait.
      std::lock_guard<std::mutex> lock(mutex_);
      work_done_.notify_one();
    }
  }
}

}  // namespace imbue
