#ifndef RSP_CORE_FILTER_PERSISTENT_MAP_H_
#define RSP_CORE_FILTER_PERSISTENT_MAP_H_

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <unordered_set>

namespace rsp::core {

// A map from small non-negative integer keys to values whose copies share structure: copying is
// O(1) (one pointer), and a write copies only the O(log_16 K) nodes on its key's path that are
// still shared with another copy (copy-on-write, detected by the shared_ptr use count). This is
// FastSLAM's landmark tree (Montemerlo et al. 2002, section 4.3) as a 16-way radix trie: resampling
// copies a particle's map in O(1), and a scan's updates cost O(k log K) per particle.
// Not thread-safe: all copies of one map must be used from one thread (the use-count test).
template <typename T>
class PersistentMap {
 public:
  const T* Find(uint64_t key) const {
    if (!root_ || key >= Capacity(depth_)) return nullptr;
    const NodeBase* node = root_.get();
    for (int level = depth_; level > 0; --level) {
      node = static_cast<const Branch*>(node)->child[Digit(key, level)].get();
      if (!node) return nullptr;
    }
    const Leaf* leaf = static_cast<const Leaf*>(node);
    return (leaf->present >> Digit(key, 0)) & 1u ? &leaf->value[Digit(key, 0)] : nullptr;
  }

  // The value of `key` for writing, or null if absent; unshares its path first.
  T* FindMutable(uint64_t key) {
    if (!Find(key)) return nullptr;
    return &UnsharedLeaf(key)->value[Digit(key, 0)];
  }

  void Set(uint64_t key, const T& value) {
    while (key >= Capacity(depth_)) Grow();
    Leaf* leaf = UnsharedLeaf(key);
    const uint32_t bit = 1u << Digit(key, 0);
    if (!(leaf->present & bit)) ++size_;
    leaf->present |= bit;
    leaf->value[Digit(key, 0)] = value;
  }

  void Erase(uint64_t key) {
    if (!Find(key)) return;
    Leaf* leaf = UnsharedLeaf(key);
    leaf->present &= ~(1u << Digit(key, 0));
    leaf->value[Digit(key, 0)] = T{};
    --size_;
  }

  size_t size() const { return size_; }

  // Calls f(key, value) for every entry in key order.
  template <typename F>
  void ForEach(F&& f) const {
    if (root_) Visit(root_.get(), depth_, 0, f);
  }

  // Adds this map's nodes to `seen`, not descending into nodes already there: over several
  // maps, the number of distinct nodes they hold together (memory accounting).
  void CollectNodes(std::unordered_set<const void*>* seen) const {
    if (root_) Collect(root_.get(), depth_, seen);
  }

 private:
  static constexpr int kBits = 4;
  static constexpr int kFanout = 1 << kBits;

  struct NodeBase {};
  struct Branch : NodeBase {
    std::array<std::shared_ptr<NodeBase>, kFanout> child;
  };
  struct Leaf : NodeBase {
    std::array<T, kFanout> value{};
    uint32_t present = 0;
  };

  static int Digit(uint64_t key, int level) {
    return static_cast<int>((key >> (kBits * level)) & (kFanout - 1));
  }
  static uint64_t Capacity(int depth) { return uint64_t{1} << (kBits * (depth + 1)); }

  void Grow() {
    if (root_) {
      auto branch = std::make_shared<Branch>();
      branch->child[0] = std::move(root_);
      root_ = std::move(branch);
    }
    ++depth_;
  }

  // Walks to key's leaf, creating absent nodes and copying shared ones on the way.
  Leaf* UnsharedLeaf(uint64_t key) {
    std::shared_ptr<NodeBase>* slot = &root_;
    for (int level = depth_; level > 0; --level) {
      if (!*slot) {
        *slot = std::make_shared<Branch>();
      } else if (slot->use_count() > 1) {
        *slot = std::make_shared<Branch>(static_cast<const Branch&>(**slot));
      }
      slot = &static_cast<Branch*>(slot->get())->child[Digit(key, level)];
    }
    if (!*slot) {
      *slot = std::make_shared<Leaf>();
    } else if (slot->use_count() > 1) {
      *slot = std::make_shared<Leaf>(static_cast<const Leaf&>(**slot));
    }
    return static_cast<Leaf*>(slot->get());
  }

  template <typename F>
  static void Visit(const NodeBase* node, int level, uint64_t prefix, F& f) {
    if (level == 0) {
      const Leaf* leaf = static_cast<const Leaf*>(node);
      for (int i = 0; i < kFanout; ++i) {
        if ((leaf->present >> i) & 1u) f(prefix * kFanout + i, leaf->value[i]);
      }
      return;
    }
    const Branch* branch = static_cast<const Branch*>(node);
    for (int i = 0; i < kFanout; ++i) {
      if (branch->child[i]) Visit(branch->child[i].get(), level - 1, prefix * kFanout + i, f);
    }
  }

  static void Collect(const NodeBase* node, int level, std::unordered_set<const void*>* seen) {
    if (!seen->insert(node).second || level == 0) return;
    for (const auto& child : static_cast<const Branch*>(node)->child) {
      if (child) Collect(child.get(), level - 1, seen);
    }
  }

  std::shared_ptr<NodeBase> root_;
  int depth_ = 0;  // Branch levels above the leaves.
  size_t size_ = 0;
};

}  // namespace rsp::core

#endif  // RSP_CORE_FILTER_PERSISTENT_MAP_H_
