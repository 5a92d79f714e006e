#include "dama/core/error.h"

#include <utility>

namespace dama {

Error::Error(std::string source, std::string what)
    : std::runtime_error(source.empty() ? what : source + ": " + what),
      source_(std::move(source)),
      detail_(std::move(what)) {}

void require(bool ok, const std::string& source, const std::string& what) {
  if (!ok) throw Error(source, what);
}

}  // namespace dama
