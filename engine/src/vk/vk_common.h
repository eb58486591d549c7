#pragma once
// Private: Vulkan-Hpp RAII types and the translation of Vulkan failures into forcefield::Error.
#include <vulkan/vulkan_raii.hpp>

#include <string>
#include <utility>

#include "forcefield/error.h"

namespace forcefield::vk_detail {

/// Runs `fn`, turning vk::SystemError (a failed Vulkan call) into Error{kVulkan} that carries the
/// VkResult and says what was being done.
template <typename Fn>
decltype(auto) vk_call(const char* what, Fn&& fn) {
  try {
    return std::forward<Fn>(fn)();
  } catch (const vk::SystemError& e) {
    throw Error(ErrorCode::kVulkan, std::string(what) + ": " + e.what(), e.code().value());
  }
}

}  // namespace forcefield::vk_detail
