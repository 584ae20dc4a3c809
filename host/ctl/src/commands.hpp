// What each ldmctl subcommand sends, what it waits for, and what it prints.
#pragma once

#include "bus.hpp"
#include "options.hpp"

namespace ldm::ctl {

// How long a command is watched for an Error frame about it (3 default heartbeat periods), and
// at least until the node has answered the marker that follows it (commands.cpp, act()).
inline constexpr std::chrono::milliseconds kConfirmWindow{300};
// From this long after the marker's answer, a heartbeat describes the node after it took the
// command (its tick is at most 1 ms; the margin covers the frames in flight behind the answer).
inline constexpr std::chrono::milliseconds kFresh{20};
// While waiting, a remote Heartbeat frame asks the node when its heartbeats are further apart.
inline constexpr std::chrono::milliseconds kAskEvery{250};

// Runs the request on the bus: prints its answers on stdout, its failures on stderr; returns the
// exit status (0, or 1 for a node's Error, a timeout or a bus failure).
int run(const Request& request, Bus& bus);

}  // namespace ldm::ctl
