#pragma once
// Disjoint sets with path halving and union by size (internal helper).
#include <numeric>
#include <vector>

namespace tmesh::detail {

class UnionFind {
public:
  explicit UnionFind(size_t n) : parent_(n), size_(n, 1) { std::iota(parent_.begin(), parent_.end(), 0); }
  int find(int x) {
    while (parent_[x] != x) x = parent_[x] = parent_[parent_[x]];
    return x;
  }
  /// Returns true if x and y were in different sets.
  bool unite(int x, int y) {
    x = find(x), y = find(y);
    if (x == y) return false;
    if (size_[x] < size_[y]) std::swap(x, y);
    parent_[y] = x;
    size_[x] += size_[y];
    return true;
  }
  int countSets() {
    int n = 0;
    for (size_t i = 0; i < parent_.size(); ++i)
      if (find(int(i)) == int(i)) ++n;
    return n;
  }
  size_t size() const { return parent_.size(); }

private:
  std::vector<int> parent_;
  std::vector<int> size_;
};

} // namespace tmesh::detail
