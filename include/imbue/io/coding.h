#pragma once
// Little-endian binary coding for checkpoints and for the state that each
// environment writes into them. A vector is a u64 count then its elements; a
// matrix i64 rows, i64 cols, then column-major elements; a string a u64 length
// then its bytes; a generator four u64 words, f64 spare normal, u8 has-spare.

#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "imbue/core/rng.h"
#include "imbue/core/status.h"

namespace imbue {

class ByteWriter {
 public:
  template <class T>
  void Put(T value) {
    char bytes[sizeof(T)];
    std::memcpy(bytes, &value, sizeof(T));
    out_.append(bytes, sizeof(T));
  }
  void PutBytes(const void* data, size_t count) { out_.append(static_cast<const char*>(data), count); }
  void PutString(std::string_view text);
  void PutVector(const Eigen::VectorXf& v);
  void PutDoubles(const std::vector<double>& v);
  void PutMatrix(const Eigen::MatrixXf& m);
  void PutRng(const RngState& rng);

  // A section: a 4-character tag, a u64 payload length, the payload.
  void BeginSection(const char* tag);
  void EndSection();

  // Room for count more bytes, so that a large file is built without the
  // string's doublings (each holds the old and the new buffer at once).
  void Reserve(size_t count) { out_.reserve(out_.size() + count); }
  std::string& bytes() { return out_; }
  size_t size() const { return out_.size(); }

 private:
  std::string out_;
  size_t length_at_ = 0;
};

// Reads one payload. Every read is bounds-checked; the first failure records
// where (the absolute byte offset in the file) and what was being read, and
// every later read fails too, so a parser can read a whole part and check once.
class ByteReader {
 public:
  // base_offset: where payload starts in the file; context names it in
  // messages ("section ENVS").
  ByteReader(std::string_view payload, size_t base_offset, std::string context)
      : bytes_(payload), base_(base_offset), context_(std::move(context)) {}

  template <class T>
  T Get(const char* what) {
    T value{};
    if (!Need(sizeof(T), what)) return value;
    std::memcpy(&value, bytes_.data() + offset_, sizeof(T));
    offset_ += sizeof(T);
    return value;
  }
  std::string GetString(const char* what);
  Eigen::VectorXf GetVector(const char* what);
  std::vector<double> GetDoubles(const char* what);
  Eigen::MatrixXf GetMatrix(const char* what);
  RngState GetRng(const char* what);
  // The bytes not read yet, consumed.
  std::string_view GetRest();

  // count elements of `size` bytes, checked without overflow before anything
  // is allocated.
  bool NeedElements(uint64_t count, size_t size, const char* what);

  // The payload must have been read exactly to its end.
  Status Finish();
  bool failed() const { return !error_.empty(); }
  // Records a failure at the current offset (the first one wins).
  void Fail(const std::string& what);
  Status status() const { return failed() ? Status::Error(error_) : Status(); }
  size_t offset() const { return base_ + offset_; }

 private:
  bool Need(uint64_t count, const char* what);
  void CopyOut(void* to, size_t count);

  std::string_view bytes_;
  size_t offset_ = 0;
  size_t base_;
  std::string context_;
  std::string error_;
};

}  // namespace imbue
