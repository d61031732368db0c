#include "tmesh/errors.h"

namespace tmesh::detail {

void throwCheckFailure(const char* expr, const char* file, int line, const std::string& message) {
  std::ostringstream os;
  os << "internal check failed: " << message << " [" << expr << " at " << file << ":" << line << "]";
  throw AlgorithmFailure(os.str());
}

void throwInvalid(const std::string& message) { throw InvalidInput(message); }

} // namespace tmesh::detail
