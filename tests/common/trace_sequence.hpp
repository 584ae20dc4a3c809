// The fixed command sequence both the host build (fake bridge) and the firmware images (STM32
// backend under QEMU) play, tick for tick: up, down, a retarget mid-move, a fault, its clearing.
#pragma once

#include <array>
#include <cstdint>

#include "ldm/command.hpp"
#include "ldm/model.hpp"

namespace ldm::trace {

// The default plant (w 41.27 rad/s, zeta 0.79 plus its back-EMF damping, 15 % -> 10 mm).
inline constexpr ModelSpec kModel{41'265'760, 803'000, 66'666'667, 100};
inline constexpr std::int32_t kLimitQ16 = 37'990;  // 57.97 %
inline constexpr std::uint32_t kLeadTicks = 4;
inline constexpr std::uint32_t kRunTicks = 2600;

inline constexpr std::array<TimedCommand, 7> kSequence{{
    {10, {CommandKind::move, PositionNm{10'000'000}}},    // up
    {500, {CommandKind::move, PositionNm{2'000'000}}},    // down
    {1000, {CommandKind::move, PositionNm{12'000'000}}},  // up again...
    {1120, {CommandKind::move, PositionNm{-4'000'000}}},  // ...retargeted mid-move, past the start
    {1700, {CommandKind::fault, {}}},                     // fault: bridge off, latched
    {1800, {CommandKind::clear_fault, {}}},
    {1900, {CommandKind::move, PositionNm{5'000'000}}},  // moves again after clearing
}};

}  // namespace ldm::trace
