// A bounded cache of decoded frames shared by the labels built in parallel.
//
// The caller registers up front how often each frame will be requested
// (AddUses); a frame is decoded on its first Get, shared by every later Get,
// and dropped as soon as its last use is released, so the memory follows the
// labels in flight, not the traversal length. Concurrent Gets of a frame wait
// for the one decode in progress instead of decoding it again. The capacity is
// a safety bound: if more frames are resident, the least recently used one
// with no Get in progress is dropped (and counted; it would be decoded again).
#pragma once

#include <tbb/task_arena.h>

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <list>
#include <memory>
#include <mutex>
#include <unordered_map>

#include "core/error.h"

namespace bipm {

struct FrameCacheStats {
  int64_t decodes = 0;    // loader calls
  int64_t hits = 0;       // Gets served without a decode
  int64_t evictions = 0;  // frames dropped by the capacity bound before their last use
  int64_t peak_resident = 0;
};

template <typename Value>
class FrameCache {
 public:
  // loader(key) decodes one frame; it must not throw (report failures inside
  // Value). It runs isolated from other TBB work of the calling thread, so a
  // waiting thread can never be asked to wait for itself.
  using Loader = std::function<std::shared_ptr<const Value>(int64_t key)>;

  FrameCache(size_t capacity, Loader loader) : capacity_(capacity), loader_(std::move(loader)) {
    BIPM_CHECK(capacity_ >= 1, "FrameCache: capacity must be >= 1");
  }

  // Declares `count` more future Gets (each followed by one Release) of key.
  void AddUses(int64_t key, int count) {
    std::lock_guard<std::mutex> lock(mutex_);
    entries_[key].uses += count;
  }

  std::shared_ptr<const Value> Get(int64_t key) {
    std::unique_lock<std::mutex> lock(mutex_);
    Entry& entry = entries_[key];
    ++entry.readers;
    Touch(key, &entry);
    if (entry.value || entry.loading) {
      if (entry.value) ++stats_.hits;
      changed_.wait(lock, [&] { return !entry.loading; });
      if (entry.value) {
        --entry.readers;
        return entry.value;
      }
    }
    // Not resident (never decoded, or evicted): decode it here.
    std::shared_ptr<const Value> value = Load(key, &entry, &lock);
    --entry.readers;
    EnforceCapacity();
    changed_.notify_all();
    return value;
  }

  // Decodes key now unless it is resident or being decoded by another
  // thread, in which case it returns at once. A worker that prefetches its
  // window's frames in order, then Gets them, decodes beside the workers
  // whose windows overlap its own instead of waiting for each of their
  // decodes in turn (the first windows of a run, a window's newest frames).
  void Prefetch(int64_t key) {
    std::unique_lock<std::mutex> lock(mutex_);
    Entry& entry = entries_[key];
    if (entry.value || entry.loading) return;
    Touch(key, &entry);
    Load(key, &entry, &lock);
    EnforceCapacity();
    changed_.notify_all();
  }

  // One use of key is over; the frame is dropped after its last one.
  void Release(int64_t key) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = entries_.find(key);
    if (it == entries_.end()) return;
    if (--it->second.uses <= 0 && it->second.readers == 0 && !it->second.loading) {
      if (it->second.value) --resident_;
      if (it->second.in_lru) lru_.erase(it->second.lru_position);
      entries_.erase(it);
    }
  }

  FrameCacheStats stats() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return stats_;
  }
  int64_t resident() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return resident_;
  }

 private:
  struct Entry {
    std::shared_ptr<const Value> value;
    int uses = 0;
    int readers = 0;
    bool loading = false;
    bool in_lru = false;
    typename std::list<int64_t>::iterator lru_position;
  };

  // Decodes key into *entry, the lock released meanwhile (the entry stays:
  // Release keeps an entry that is loading).
  std::shared_ptr<const Value> Load(int64_t key, Entry* entry, std::unique_lock<std::mutex>* lock) {
    entry->loading = true;
    ++stats_.decodes;
    lock->unlock();
    std::shared_ptr<const Value> value;
    tbb::this_task_arena::isolate([&] { value = loader_(key); });
    lock->lock();
    entry->value = value;
    entry->loading = false;
    ++resident_;
    stats_.peak_resident = std::max<int64_t>(stats_.peak_resident, resident_);
    return value;
  }

  void Touch(int64_t key, Entry* entry) {
    if (entry->in_lru) lru_.erase(entry->lru_position);
    lru_.push_front(key);
    entry->lru_position = lru_.begin();
    entry->in_lru = true;
  }

  void EnforceCapacity() {
    auto it = lru_.end();
    while (resident_ > static_cast<int64_t>(capacity_) && it != lru_.begin()) {
      --it;
      Entry& entry = entries_[*it];
      if (entry.value && entry.readers == 0 && !entry.loading) {
        entry.value.reset();
        --resident_;
        ++stats_.evictions;
      }
    }
  }

  const size_t capacity_;
  Loader loader_;
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  std::unordered_map<int64_t, Entry> entries_;
  std::list<int64_t> lru_;
  int64_t resident_ = 0;
  FrameCacheStats stats_;
};

}  // namespace bipm
