// libFuzzer harness: model and view deserialisation (the "RQOB" blobs of core/model, what the
// memory store keeps and what a corrupt database row could hold); a blob that deserialises
// must serialise back to a blob that deserialises to the same bytes again.
#include <cstddef>
#include <cstdint>
#include <string>

#include "core/model/model.h"

using namespace reacq;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  StatusOr<Object> object = DeserializeObject(bytes);
  if (object.ok()) {
    const std::string again = SerializeObject(*object);
    StatusOr<Object> round = DeserializeObject(again);
    if (!round.ok() || SerializeObject(*round) != again) __builtin_trap();
  }
  StatusOr<View> view = DeserializeView(bytes);
  if (view.ok()) {
    const std::string again = SerializeView(*view);
    StatusOr<View> round = DeserializeView(again);
    if (!round.ok() || SerializeView(*round) != again) __builtin_trap();
  }
  return 0;
}
