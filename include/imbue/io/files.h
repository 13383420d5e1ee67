#pragma once
// Durable file writes: a temporary file beside the target, fsync, rename over
// the target, fsync of the directory. A crash at any moment leaves either the
// old file or the new one, never a torn one.

#include <string>
#include <string_view>

namespace imbue {

// Returns false and sets *error (naming the file) on failure.
bool WriteFileAtomically(const std::string& path, std::string_view contents, std::string* error);

// Reads a whole file; false and *error naming the file if it cannot.
bool ReadFile(const std::string& path, std::string* contents, std::string* error);

}  // namespace imbue
