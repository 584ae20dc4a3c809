// Memory-mapped register access: a peripheral's register block as a struct of volatile words at
// its base address. One helper so every cast from an address lives in one place.
#pragma once

#include <cstdint>

namespace ldm::hal::stm32 {

using Reg = volatile std::uint32_t;

// The register block `Block` at `base` (a peripheral base address from the reference manual).
template <class Block>
inline Block& block_at(std::uintptr_t base) noexcept {
  return *reinterpret_cast<Block*>(base);
}

}  // namespace ldm::hal::stm32
